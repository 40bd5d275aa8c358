"""Baselines of the same equations for the benchmark suite: `equations` (the model as
plain scalar arithmetic), `scipy_baseline` (SciPy `solve_ivp` in a Python loop) and
`casadi_baseline` (CasADi SX: CVODES, and a fixed-step RK4 generated as C and mapped over
threads). CasADi and a C compiler are benchmark extras (`pip install -e ".[bench]"`), never
runtime dependencies of jaxtruck."""

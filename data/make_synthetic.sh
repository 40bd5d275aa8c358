#!/usr/bin/env bash
# The shipped synthetic data set (data/synthetic/): the seven identification manoeuvres of
# `jaxtruck make-data`, 50 Hz, white noise at the default levels (0.01 m/s, 0.002 rad/s,
# 0.05 deg, 0.05 m/s^2), noise seed 0, with a "true" truck that differs from the nominal one:
# front / drive / trailer cornering stiffness x 0.9 / 1.1 / 0.92, trailer CoG height x 1.05,
# trailer roll inertia x 1.15, trailer yaw inertia x 0.9, tractor yaw inertia x 1.1, trailer
# anti-roll stiffness x 0.85. Regenerate with: bash data/make_synthetic.sh
set -euo pipefail
cd "$(dirname "$0")/.."
jaxtruck make-data --out data/synthetic --seed 0 --dt 0.02 --set \
  axles.front.C_alpha=180000 axles.drive.C_alpha=506000 axles.trailer.C_alpha=303600 \
  trailer.h=2.0475 trailer.Ixx=50600 trailer.Izz=135000 tractor.Izz=38500 \
  axles.trailer.k_arb=340000

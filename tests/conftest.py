import jax


# float64 is the reference for every test
jax.config.update("jax_enable_x64", True)


import pytest  # noqa: E402


def pytest_configure(config):
    """Every test process (each xdist worker too) compiles with the CPU-backend settings the
    command line uses (`jaxtruck.configure_host`, without splitting the host into devices;
    XLA_FLAGS already set win), set before JAX starts its backend. Imported here, not at the
    top, so that jaxtyping's import hook sees jaxtruck first."""
    import os

    from jaxtruck._host import host_flags

    os.environ["XLA_FLAGS"] = host_flags()


@pytest.fixture(scope="session")
def ic_protocol():
    """The paper's protocol on the increasing curve at the nominal parameters (shared by the
    ensemble and propagation tests: the nominal closed-loop run takes a few seconds)."""
    import jaxtruck as jt
    from jaxtruck.uncertainty import make_protocol

    return make_protocol(jt.increasing_curve(), jt.TruckParams.nominal())

import jax


# float64 is the reference for every test
jax.config.update("jax_enable_x64", True)


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def ic_protocol():
    """The paper's protocol on the increasing curve at the nominal parameters (shared by the
    ensemble and propagation tests: the nominal closed-loop run takes a few seconds)."""
    import jaxtruck as jt
    from jaxtruck.uncertainty import make_protocol

    return make_protocol(jt.increasing_curve(), jt.TruckParams.nominal())

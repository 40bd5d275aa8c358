import jax


# float64 is the reference for every test
jax.config.update("jax_enable_x64", True)

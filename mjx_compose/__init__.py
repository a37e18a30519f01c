"""mjx-compose: compose motor controllers for simulated humanoids on MuJoCo MJX.

Importing this package sets up JAX (one host device per core, persistent
compilation cache): see `mjx_compose._jax_setup`.
"""

from mjx_compose import _jax_setup

_jax_setup.configure_jax()
_jax_setup.quiet_mjx_import()

from mjx_compose.errors import UserError  # noqa: E402
from mjx_compose.model import MODEL_NAMES, Model, load_model  # noqa: E402

__all__ = ["MODEL_NAMES", "Model", "UserError", "load_model"]
__version__ = "0.1.0"

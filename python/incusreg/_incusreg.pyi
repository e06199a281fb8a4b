"""Type stubs of the compiled extension ``incusreg._incusreg``."""

import numpy as np
import numpy.typing as npt

__version__: str

# --- mesh ---

# --- geodesic ---

# --- pnp ---

# --- render ---

"""incusreg: monocular microscope-to-CT registration by 6D pose estimation of the incus.

The geometry (meshes, geodesics, rendering, PnP) is the Rust core, exposed by the compiled
extension ``incusreg._incusreg``; this package adds data synthesis, training and export on top.
"""

from incusreg._incusreg import *  # noqa: F401,F403  (the extension's functions are the API)
from incusreg._incusreg import __version__

__all__ = ["__version__"]

"""gaitlib: an offline gait-library generator (hybrid DIRCON on non-flat terrain) and viewer.

The parts install under this one namespace, each from its own top-level folder:
``gaitlib.models`` (the robot), ``gaitlib.generator`` (the optimization),
``gaitlib.library`` (the HDF5 file, reader, interpolation), ``gaitlib.server``
(FastAPI and viser) and ``gaitlib.web`` (the page).  ``gaitlib.cli`` is the
``gaitlib`` command, a dispatcher above generator and server.
"""

from pkgutil import extend_path

# The sub-packages live in sibling folders (setuptools ``package-dir``): an editable
# install finds them through its finder, a wheel through site-packages; extending the
# path lets a checkout's ``gaitlib/`` on ``sys.path`` coexist with either.
__path__ = extend_path(__path__, __name__)

__version__ = "0.1.0"

"""What the worker processes' forkserver imports before it forks any of them (pools.py).

The tasks' module, and the contact and reach kernels and rdw_core.libm's ufuncs compiled
(or loaded from numba's cache) once here: every worker inherits them, so none pays for
them again and no first decision waits for the compiler. The service's own process never
loads numba.
"""

import logging

from rdw_core import contact_kernel, libm, reach_kernel
from server.shell import workers  # noqa: F401  (imported for the workers to inherit)

try:
    contact_kernel.compile_now()
    reach_kernel.compile_now()
    libm.compile_all()
except Exception:  # the workers then compile them themselves, on first use
    logging.getLogger("fairwalk").exception("the compiled kernels did not compile in advance")

"""The grainsim application: command line and jobs."""

import os

#: numba's threading layers in the order grainsim's processes try them: OpenMP, else
#: numba's own work queue, TBB last. Chosen because the TBB that Open3D loads into the
#: process is older than numba accepts, and numba would say so in a warning on every run.
NUMBA_THREADING_LAYERS = ("omp", "workqueue", "tbb")

# numba reads its configuration from the environment when it is first imported, so the
# choice is made here, before any command loads a compiled kernel; worker processes
# inherit it. A layer the user chose is left alone.
if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
    os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = " ".join(NUMBA_THREADING_LAYERS)

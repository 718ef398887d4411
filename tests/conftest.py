import os
import sys
from pathlib import Path

import pytest

# One torch (OpenMP) thread: the tests share a few cores with other work, and the torch results
# they compare bit for bit are computed the same way in every test. Set before torch is first
# imported, which reads it once.
os.environ.setdefault("OMP_NUM_THREADS", "1")

# The numpy references live beside the tests.
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(autouse=True)
def _one_torch_thread(monkeypatch):
    """Hold torch at one thread in every test, also where the code under test asks for more
    (a config's ``torch_threads``): beside other work on two cores, two OpenMP threads spin
    against it, and an imitation fit ran 30 times slower with them than with one."""
    torch = sys.modules.get("torch")
    if torch is not None:
        set_num_threads = torch.set_num_threads
        set_num_threads(1)
        monkeypatch.setattr(torch, "set_num_threads", lambda n: set_num_threads(1))
    yield

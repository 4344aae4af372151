"""Nothing the suite imports reaches the network (albumentations' update check is switched off)."""

import subprocess
import sys

PROBE = """
import socket
calls = []
real = socket.create_connection
socket.create_connection = lambda *a, **k: calls.append(a) or real(*a, **k)
import {module}
print(len(calls))
"""


def test_importing_the_packages_opens_no_connection():
    for module in ("pointer10k.synth", "baselines.vdn.data", "benchmark.runner"):
        out = subprocess.run([sys.executable, "-c", PROBE.format(module=module)], capture_output=True, text=True,
                             check=True, env={"PATH": "/usr/bin:/bin"})
        assert out.stdout.strip() == "0", (module, out.stdout, out.stderr[-500:])

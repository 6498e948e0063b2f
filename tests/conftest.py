"""Suite-wide collection rules.

Under pytest-xdist (``BIMANUAL_TEST_WORKERS=2 scripts/test.sh``: ``-n 2 --dist loadgroup``) every
browser test runs on one worker, in file order, as in a serial run (one headless Chromium at a
time: two software-rendered WebGL views at once on a 2-core machine starve each other's frame
deadlines), and the other tests stay with their module (module-scoped servers and worlds are
built once and their tests keep their order); modules are spread over the workers.
"""

from __future__ import annotations

import pytest


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups into the node ids
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        group = "browser" if item.get_closest_marker("browser") else item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group(group))

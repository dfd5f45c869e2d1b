"""The sizes a test runs at in each tier (tests/README.md, "Tiers").

``make test`` runs the quick size of every test; ``make test-long`` the
full one (marked ``long``). A claim checked at both sizes is the same
assertion, only over fewer cases or a shorter run in the quick tier.
"""

from __future__ import annotations

import pytest


def sizes(quick, full, unit: str = ""):
    """Parameters for ``@pytest.mark.parametrize``: ``quick`` in make test, ``full`` in
    make test-long (ids ``quick-<value><unit>`` and ``long-<value><unit>``)."""
    return [pytest.param(quick, id=f"quick-{quick:g}{unit}"),
            pytest.param(full, id=f"long-{full:g}{unit}", marks=pytest.mark.long)]

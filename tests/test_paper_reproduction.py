"""The conclusions of the review's section 4.1 (Tables 1 and 2), asserted on the synthetic
pair built like the paper's (benchmarks/zhang_tables.py gives the full tables; the checks live in
explorer.comparison)."""

import pytest

from explorer.comparison import mean_distances, ordering_checks


@pytest.mark.slow
def test_review_ordering_holds():
    d = mean_distances(seeds=4, samples=5000)
    failed = [name for name, ok in ordering_checks(d).items() if not ok]
    assert not failed, (failed, d)

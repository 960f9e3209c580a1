"""The paper preset's tables, bit for bit, against stored digests (see tests/digests.py).

A change that moves any of them moves a published number: it must be intended, and the
digests regenerated in a commit that says which cases moved and why.
"""

import json

import pytest

from tests import digests

STORED = json.loads(digests.STORED.read_text())


@pytest.mark.parametrize("case", digests.cases(), ids=lambda c: digests.key(*c))
def test_the_tables_are_bit_identical_to_the_stored_digests(case):
    assert digests.run_digests(*case) == STORED[digests.key(*case)]


def test_every_stored_case_is_still_run():
    assert set(STORED) == {digests.key(*c) for c in digests.cases()}

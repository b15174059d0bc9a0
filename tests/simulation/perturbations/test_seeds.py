"""One stream per source from one seed: reproducible, independent of the other sources."""

from __future__ import annotations

import numpy as np

from coop_qp.simulation.perturbations.seeds import SOURCES, RandomStreams


def test_same_seed_same_streams_another_seed_others():
    """Two RandomStreams of one seed draw the same numbers per source; another seed, others;
    the sources differ from each other."""
    a, b, c = RandomStreams.from_seed(5), RandomStreams.from_seed(5), RandomStreams.from_seed(6)
    draws = {s: a[s].standard_normal(4) for s in SOURCES}
    for s in SOURCES:
        np.testing.assert_array_equal(b[s].standard_normal(4), draws[s])
        assert not np.allclose(c[s].standard_normal(4), draws[s])
    assert len({tuple(v) for v in draws.values()}) == len(SOURCES)


def test_a_source_does_not_depend_on_the_others_use():
    """Drawing from one source does not move another's stream."""
    a, b = RandomStreams.from_seed(11), RandomStreams.from_seed(11)
    a["joint_sensing"].standard_normal(1000)
    np.testing.assert_array_equal(a["belief"].standard_normal(3), b["belief"].standard_normal(3))

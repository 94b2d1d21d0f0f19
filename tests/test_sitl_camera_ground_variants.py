"""CameraSim ground_variants: landings share a few ground textures, built once per process."""

import numpy as np
import pytest

from sitl.camera import CameraSim


def test_landings_share_the_variant_textures_and_keep_their_own_noise():
    a = CameraSim("thesis65", "default", np.random.default_rng(11), ground_variants=1)
    b = CameraSim("thesis65", "default", np.random.default_rng(12), ground_variants=1)
    assert a._ground is b._ground  # one landing site, one texture object: built once
    assert not np.array_equal(a._noise[0], b._noise[0])  # sensor noise still per landing


def test_without_variants_every_seed_has_its_own_ground():
    a = CameraSim("thesis65", "default", np.random.default_rng(11))
    b = CameraSim("thesis65", "default", np.random.default_rng(12))
    assert not np.array_equal(a._ground, b._ground)


def test_the_option_changes_only_the_texture_not_the_other_streams():
    a = CameraSim("thesis65", "default", np.random.default_rng(5))
    b = CameraSim("thesis65", "default", np.random.default_rng(5), ground_variants=8)
    assert np.array_equal(a._noise[0], b._noise[0])
    assert [a.sample_delay_s() for _ in range(5)] == [b.sample_delay_s() for _ in range(5)]


@pytest.mark.parametrize("bad", [0, -3])
def test_bad_variant_count_is_refused(bad):
    with pytest.raises(ValueError, match="ground_variants"):
        CameraSim("thesis65", "default", np.random.default_rng(1), ground_variants=bad)

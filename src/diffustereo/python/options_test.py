"""Options: keywords named as the C++ fields, checked like the CLI's."""

import pytest

import diffustereo as ds


def test_keywords_set_fields_and_nested_options_take_dicts():
    o = ds.ReconstructOptions(method="classical", steps=5,
                              fuse={"poisson_depth": 10, "icp": False})
    assert o.method == "classical" and o.steps == 5
    assert o.fuse.poisson_depth == 10 and o.fuse.icp is False
    # Fields not named keep the C++ defaults.
    assert o.fuse.voxel_m == ds.FuseOptions().voxel_m
    assert o.to_dict()["fuse"]["poisson_depth"] == 10


def test_nested_options_are_writable_in_place():
    o = ds.CoarseOptions()
    o.mvs.window_radius = 5
    o.body.enabled = False
    assert o.mvs.window_radius == 5 and not o.body.enabled


def test_unknown_names_and_bad_values_are_refused():
    with pytest.raises(TypeError, match="no option 'poisson'"):
        ds.FuseOptions(poisson=9)
    with pytest.raises(ValueError, match="method"):
        ds.ReconstructOptions(method="magic")
    with pytest.raises(ValueError, match="steps"):
        ds.ReconstructOptions(steps=0).check()
    with pytest.raises(TypeError):
        ds.FuseOptions(poisson_depth="deep")


def test_copies_are_independent():
    a = ds.CoarseOptions(refine_rounds=2)
    b = a.copy()
    b.refine_rounds = 1
    assert a.refine_rounds == 2 and a != b and a == ds.CoarseOptions(refine_rounds=2)


def test_costnet_options_are_fields_and_checked():
    o = ds.ReconstructOptions(method="costnet", min_confidence=0.7)
    assert o.method == "costnet" and o.min_confidence == 0.7
    with pytest.raises(ValueError, match="min-confidence"):
        ds.ReconstructOptions(min_confidence=1.5).check()
    s = ds.StereoOptions(costnet_keeps_classical=False)
    assert not s.costnet_keeps_classical

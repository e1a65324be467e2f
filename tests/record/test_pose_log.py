"""Pose logging's arrays in Rerun's own types (:mod:`rollo.record.pose_log`)."""

from __future__ import annotations

import numpy as np
import rerun as rr
from rerun.components import LineStrip3DBatch

from rollo.record.pose_log import strips_array


def test_strips_are_the_arrow_array_rerun_makes_of_them() -> None:
    strips = np.random.default_rng(4).normal(size=(500, 20, 3))
    made = strips_array(strips)  # float64 in, float32 out, as Rerun's own conversion rounds them
    single = strips.astype(np.float32)
    assert made.equals(LineStrip3DBatch(single).as_arrow_array())
    assert len(made) == 500 and made[3].as_py()[7] == [float(v) for v in strips[3, 7].astype(np.float32)]
    # taken as it is by the archetype: the same column as from the points themselves
    one_each = np.ones(500, dtype=np.int64)
    ours = rr.LineStrips3D.columns(strips=made).partition(one_each)
    theirs = rr.LineStrips3D.columns(strips=single).partition(one_each)
    assert [c.as_arrow_array().equals(d.as_arrow_array()) for c, d in zip(ours, theirs, strict=True)] == [True]
    assert len(strips_array(np.zeros((0, 2, 3)))) == 0

"""The reach of Dexter's arms over the table, measured from the world (the learners must find it)."""

from sim.reach import reach_limit


def test_reach_limit_is_measured_and_near_the_seeds_boundary():
    left, right = reach_limit("left"), reach_limit("right")
    print(f"Dexter reach limit on the table: left {left:.3f} m, right {right:.3f} m (x in Dexter's frame)")
    assert abs(left - right) < 0.005  # the two arms are mirror images
    # seed 001 found x = 1.09 m and seed 000 x > 1.2 m on the real Dexter; the model is built for that range
    assert 1.05 < left < 1.2

from gcs.paper.moving_obstacles import NO_DAMPING_K_VO, render, sweep


def test_a_small_sweep_measures_the_damping_and_renders_its_section():
    mo = sweep(speeds_mps=(8.0,), angles_deg=(90.0,), duration_s=90.0)
    damped, undamped = mo.run(8.0, 90.0, damped=True), mo.run(8.0, 90.0, damped=False)
    assert damped.k_vo == mo.k_vo and undamped.k_vo == NO_DAMPING_K_VO
    # The damping keeps the aircraft further off but carries the swarm along with it.
    assert damped.closest_approach_m > undamped.closest_approach_m
    assert damped.displaced_m > undamped.displaced_m > 0.0
    assert damped.closest_approach_m >= mo.clearance_m
    out: list[str] = []
    render(mo, out.append, out)
    text = "\n".join(out)
    assert "## Moving obstacles" in text and "| 8 |" in text and "Smallest closest approach" in text

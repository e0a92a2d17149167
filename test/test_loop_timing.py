"""The loop's own timing (furuta_common.loop_timing): kept, saved, and read back as hops."""
import numpy as np
import pytest

from furuta_common.loop_timing import LoopTiming, hop_figures


def _as_on_the_graph(stamp_s: float) -> float:
    """A stamp as the controller sends it back: through sec/nanosec to a double again."""
    ns = int(round(stamp_s * 1e9))
    return ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9


def test_hops_are_matched_to_their_samples_on_real_clock_values(tmp_path):
    """Stamps of today's wall clock (1.77e9 s, a double's step there is 0.24 us): every
    answer found its sample although it came back not bit-equal; a sample answered twice
    keeps its first answer; an unanswered one is counted; the window keeps its samples."""
    h = 0.002
    t0 = 1_766_631_600.123456
    rng = np.random.default_rng(3)
    timing = LoopTiming(capacity=1000)
    hops = rng.uniform(300e-6, 900e-6, 200)
    unanswered = {17, 18, 150}
    answers = []
    for k in range(200):
        stamp = t0 + k * h
        timing.tick_started()
        timing.stepped()
        timing.published(stamp)
        if k not in unanswered:
            answers.append((_as_on_the_graph(stamp), stamp + hops[k]))
        if k == 40:                                     # a second, later answer to sample 40
            answers.append((_as_on_the_graph(stamp), stamp + hops[k] + 5e-4))
    for back, arrival in sorted(answers, key=lambda a: a[1]):
        timing.answered(back, arrival)
    path = timing.save(tmp_path / "t" / "timing.npz")

    f = hop_figures(path)
    assert f["unanswered"] == 3
    assert np.isnan(f["hop_s"][sorted(unanswered)]).all()
    answered = np.array([k for k in range(200) if k not in unanswered])
    # the hop is a difference of doubles near 1.77e9: good to a few of their steps
    np.testing.assert_allclose(f["hop_s"][answered], hops[answered], atol=1e-6)
    assert f["hop_s"][40] == pytest.approx(hops[40], abs=1e-6)      # the first answer
    assert (f["step_s"] >= 0).all() and (f["publish_s"] >= 0).all()

    window = hop_figures(path, since_s=t0 + 50 * h - 1e-4, until_s=t0 + 100 * h - 1e-4)
    assert window["stamps"].size == 50 and window["unanswered"] == 0
    np.testing.assert_allclose(window["hop_s"], hops[50:100], atol=1e-6)


def test_a_command_for_no_kept_sample_is_not_taken_for_a_neighbour(tmp_path):
    """An answer 0.5 ms off any stamp (another run's, a clock step) matches nothing."""
    timing = LoopTiming(capacity=10)
    for k in range(3):
        timing.published(100.0 + k * 0.01)
    timing.answered(100.0105, 100.0110)
    f = hop_figures(timing.save(tmp_path / "timing.npz"))
    assert f["unanswered"] == 3 and np.isnan(f["hop_s"]).all()


def test_beyond_its_capacity_it_counts_instead_of_growing(tmp_path):
    timing = LoopTiming(capacity=2)
    for k in range(5):
        timing.published(float(k))
        timing.answered(float(k), k + 0.001)
    assert timing.dropped == 6
    f = hop_figures(timing.save(tmp_path / "timing.npz"))
    assert f["stamps"].tolist() == [0.0, 1.0]
    np.testing.assert_allclose(f["hop_s"], [0.001, 0.001])
    with pytest.raises(ValueError, match="capacity"):
        LoopTiming(capacity=0)


def test_the_hop_splits_into_parts_that_add_up_to_it(tmp_path, monkeypatch):
    """A plant and a controller timed on one (fake) wall clock: each part is what was
    spent there, and the parts of an answered sample add up to its hop."""
    import furuta_common.loop_timing as lt
    from furuta_common.loop_timing import HOP_PARTS, hop_parts
    now = [0.0]
    monkeypatch.setattr(lt.time, "time", lambda: now[0])
    plant, controller = LoopTiming(100), LoopTiming(100)
    spent = {"plant_publish": 150e-6, "to_controller": 400e-6, "controller_step": 60e-6,
             "controller_publish": 90e-6, "to_plant": 250e-6}
    for k in range(20):
        stamp = 1_766_631_600.0 + 0.01 * k
        now[0] = stamp - 300e-6
        plant.tick_started()
        plant.stepped()
        now[0] = stamp + spent["plant_publish"]
        plant.published(stamp)
        if k == 7:
            continue                                   # never answered
        now[0] += spent["to_controller"]
        controller.tick_started()
        now[0] += spent["controller_step"]
        controller.stepped()
        now[0] += spent["controller_publish"]
        controller.published(_as_on_the_graph(stamp))
        now[0] += spent["to_plant"]
        plant.answered(_as_on_the_graph(stamp), now[0])
    p = hop_figures(plant.save(tmp_path / "plant.npz"))
    c = hop_figures(controller.save(tmp_path / "controller.npz"))
    parts = hop_parts(p, c)
    assert tuple(parts) == HOP_PARTS
    for name in HOP_PARTS:
        assert parts[name].size == 19
        np.testing.assert_allclose(parts[name], spent[name], atol=1e-6)
    answered = np.isfinite(p["hop_s"])
    np.testing.assert_allclose(sum(parts.values()), p["hop_s"][answered], atol=1e-6)

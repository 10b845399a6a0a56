import numpy as np

from stgnit_ros.data.eth_ucy import Recording, load_test_recordings, pc_removed, read_recording, windows


def test_pc_rule_on_rows():
    # sha256("biwi_hotel:0:3")[:8] = 69ab7a20 -> % 100 = 0 (removed);
    # "biwi_hotel:10:4" -> ccc26888 -> 8 (removed); "biwi_hotel:0:4" -> 1c924482 -> 42 (kept).
    assert pc_removed("biwi_hotel", 0, 3)
    assert pc_removed("biwi_hotel", 10, 4)
    assert not pc_removed("biwi_hotel", 0, 4)
    assert not pc_removed("biwi_eth", 780, 1)  # -> 3482f562 % 100 = 30


def _recording() -> Recording:
    s, p = 25, 3
    pos = np.full((s, p, 2), np.nan)
    pos[:, 0] = np.stack([np.arange(s), np.zeros(s)], axis=1)  # always there
    pos[5:, 1] = 1.0  # enters at step 5
    pos[:, 2] = 2.0
    pos[3, 2] = np.nan  # mid-history gap
    removed = np.zeros((s, p), dtype=bool)
    removed[12, 0] = True  # p-c removes one row of ped 0 from histories
    return Recording("synthetic", pos, np.array([10, 11, 12]), 0, removed)


def test_windows_conditions():
    rec = _recording()
    f = windows(rec, "f")
    p = windows(rec, "p")
    pc = windows(rec, "p-c")
    first_f, first_p = f[0], p[0]
    assert first_f.start == 0 and first_f.ped_ids.tolist() == [10]  # ped 12 has a gap, ped 11 absent
    # Ped 11 enters at step 5: seen at 5, 6, 7 (3 steps incl. t0) -> predicted in p, absent in f.
    assert first_p.ped_ids.tolist() == [10, 11, 12] and first_p.predict.tolist() == [True, True, True]
    w_minus = next(w for w in p if w.start == 0)
    assert w_minus.history.shape == (8, 3, 2)
    assert not any(11 in w.ped_ids for w in f if w.start < 5)
    # p-c: ped 10's row at step 12 is gone from every history, never from a future.
    in_hist = [w for w in pc if w.start <= 12 < w.start + 8]
    in_fut = [w for w in pc if w.start + 8 <= 12 < w.start + 20]
    assert in_hist and in_fut
    assert all(np.isnan(w.history[12 - w.start, 0]).all() for w in in_hist)
    assert all(np.isfinite(w.future[12 - w.start - 8, 0]).all() for w in in_fut)
    assert all(np.isfinite(w.history[12 - w.start, 0]).all() for w in p if w.start <= 12 < w.start + 8)


def test_real_recordings(data_root):
    rec = read_recording(data_root / "eth_ucy" / "all_data" / "biwi_hotel.txt")
    n_obs = np.isfinite(rec.positions[..., 0]).sum()
    assert n_obs == 6543  # one grid cell per row of the file
    assert int(rec.removed.sum()) == 663  # p-c: rows removed from histories, exactly
    assert not (rec.removed & ~np.isfinite(rec.positions[..., 0])).any()  # only rows that exist
    hotel = load_test_recordings(data_root, "hotel")[0]
    assert hotel.grid is not None and hotel.grid.occupied.any()
    # Pedestrians rarely stand inside the EWAP obstacles once the map is projected row-first.
    inside = hotel.grid.contains_occupied(hotel.positions[np.isfinite(hotel.positions[..., 0])])
    assert inside.mean() < 0.01


def test_pc_removal_counts_the_rows_of_the_file(data_root):
    """The protocol's rule applied row by row to ``biwi_hotel.txt`` (``frame_id ped_id x y``): 663 of its 6,543 rows."""
    rows = np.loadtxt(data_root / "eth_ucy" / "all_data" / "biwi_hotel.txt", ndmin=2)
    assert len(rows) == 6543
    assert sum(pc_removed("biwi_hotel", f, p) for f, p in rows[:, :2]) == 663

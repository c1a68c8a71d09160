"""The numbers the paper reports, for putting ours beside them (``msdpn-bench reproduce``).

RMSE in millimetres for the KAIST RGBD-scan dataset (Tables I-III), metres for KITTI (Table IV);
REL unitless; deltas in percent; ``None`` where the paper gives no value. Figs. 5 and 6 are plots
without numbers beyond what the text says (kept in :data:`FIGURE_CLAIMS`).
"""

from __future__ import annotations

from typing import NamedTuple


class PaperRow(NamedTuple):
    """One row of a table of the paper."""

    rmse: float
    rel: float | None
    delta1: float
    delta2: float | None = None
    delta3: float | None = None


#: Table I (KAIST, N = 2): (loss, input method) -> metrics; RMSE in mm.
TABLE_I: dict[tuple[str, str], PaperRow] = {
    ("liao", "proj-d"): PaperRow(540, 0.122, 88.4),
    ("liao", "ref-d"): PaperRow(504, 0.101, 89.9),
    ("l1", "proj-d"): PaperRow(496, 0.098, 90.0),
    ("l1", "ref-d"): PaperRow(491, 0.096, 90.5),
}

#: Table II (KAIST, ref-d): ablation row name -> metrics; RMSE in mm.
TABLE_II: dict[str, PaperRow] = {
    "1": PaperRow(512, 0.107, 89.2),
    "2-none": PaperRow(516, 0.107, 89.2),
    "2-connection": PaperRow(506, 0.103, 89.9),
    "2-conv": PaperRow(491, 0.096, 90.5),
    "4-conv": PaperRow(485, 0.098, 90.0),
}

#: Table III (KAIST): (model, input method) -> metrics; RMSE in mm.
TABLE_III: dict[tuple[str, str], PaperRow] = {
    ("liao", "proj-d"): PaperRow(640, 0.132, 83.8, 93.7, 97.0),
    ("ma-karaman", "proj-d"): PaperRow(504, 0.102, 89.7, 96.0, 98.0),
    ("msdpn", "proj-d"): PaperRow(496, 0.098, 90.0, 96.1, 98.0),
    ("liao", "ref-d"): PaperRow(534, 0.109, 87.9, 95.4, 97.8),
    ("ma-karaman", "ref-d"): PaperRow(516, 0.107, 89.2, 95.8, 98.0),
    ("msdpn", "ref-d"): PaperRow(491, 0.096, 90.5, 96.3, 98.2),
}

#: Table IV (KITTI odometry): (model, input method) -> metrics; RMSE in m. The paper's RGB rows
#: of other methods are quoted from Ma and Karaman; "RGBd" is proj-d of the simulated scan.
TABLE_IV: dict[tuple[str, str], PaperRow] = {
    ("ma-karaman", "rgb"): PaperRow(6.266, 0.208, 59.1),
    ("msdpn", "rgb"): PaperRow(4.656, 0.104, 87.3),
    ("liao", "proj-d"): PaperRow(4.500, 0.113, 87.4),
    ("ma-karaman", "proj-d"): PaperRow(4.093, 0.084, 91.1),
    ("cheng-cspn", "proj-d"): PaperRow(4.017, 0.090, 90.9),
    ("msdpn", "proj-d"): PaperRow(3.834, 0.090, 91.5),
}

#: The rows of the paper's tables that it quotes from other papers rather than trained itself.
QUOTED: frozenset[tuple[str, str]] = frozenset({("ma-karaman", "rgb")})

#: Params and multiply-accumulates (the paper's "FLOPs") at 228x304, Table III.
SIZES: dict[str, tuple[float, float]] = {
    "liao": (48.7e6, 39.8e9), "ma-karaman": (63.6e6, 42.8e9), "msdpn": (47.4e6, 30.0e9),
}

#: What the text says of the figures that have no table.
FIGURE_CLAIMS = {
    "fig5": "ref-d outperforms proj-d with over 50% of the beams; proj-d tends to outperform "
            "ref-d below 50% (Sec. V-A); hence ref-d for 0.25-deg LiDARs (a Hokuyo UST-20LX), "
            "proj-d for 1.0-deg ones (an LDS-01)",
    "fig6": "on NCLT, ref-d is better than proj-d on every test date, with 4.77 m RMSE and "
            "71.83% delta1 (Sec. V-B)",
}

"""``hgm site make|show``: synthetic sites (the wind truth the simulator flies in) and their maps.

``hgm site make --kind {calm,breezy,valley,gusty} --seed S [--area W H] -o SITE.nc``
writes a synthetic site (:func:`hgm.sim.site.make_site`; format in
``docs/formats/site.md``), byte-identical for the same options. ``hgm site show
SITE.nc -o site.png`` draws its wind: arrows over a wind-speed colour map, hidden
obstacles dashed, axes in metres. Neither overwrites an output without ``--force``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from hgm.cli.common import add_output, add_seed
from hgm.fileio import atomic_path, check_distinct, check_writable

#: Largest side (m) of a synthetic site's area (as for missions).
MAX_SIDE = 1.0e5


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("site", help="make or show a site (wind, gusts, hidden obstacles)",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="site_command", metavar="ACTION", required=True,
                           parser_class=type(p))
    from hgm.sim.site import SITE_KINDS

    mk = sub.add_parser("make", help="write a synthetic site file",
                        description="Write a synthetic site file (netCDF).")
    mk.add_argument("--kind", choices=SITE_KINDS, required=True, help="kind of site")
    add_seed(mk)
    mk.add_argument("--area", nargs=2, type=_side, default=(1000.0, 1000.0), metavar=("W", "H"),
                    help="area width and height in m (default 1000 1000)")
    mk.add_argument("--resolution", type=_side, default=50.0,
                    help="grid cell size in m (default 50)")
    add_output(mk, help="site netCDF file to write")
    mk.set_defaults(run=run_make)
    sh = sub.add_parser("show", help="draw a site's wind field",
                        description="Draw a site's wind field (PNG).")
    sh.add_argument("site", help="site netCDF file")
    add_output(sh, help="PNG file to write")
    sh.set_defaults(run=run_show)


def _side(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (0 < v <= MAX_SIDE and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a length in (0, {MAX_SIDE:g}] m, got {text}")
    return v


def run_make(args: argparse.Namespace) -> int:
    from hgm.sim.site import make_site, save_site

    check_writable(args.output, args.force)
    site = make_site(args.kind, args.seed, area=tuple(args.area), resolution=args.resolution)
    save_site(site, args.output)
    print(f"wrote {args.output}: {args.kind} site, {site.x.size} x {site.y.size} cells, peak wind "
          f"{site.speed().max():.1f} m/s, {site.hidden.shape[0]} hidden obstacle(s)")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from hgm.sim.site import load_site

    site = load_site(args.site)
    check_writable(args.output, args.force)
    check_distinct({"site": args.site}, {"-o output": args.output})
    fig = site_figure(site, title=Path(args.site).name)
    import matplotlib.pyplot as plt

    with atomic_path(args.output, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {args.output}: peak wind {site.speed().max():.1f} m/s")
    return 0


def site_figure(site: Any, title: str = "") -> Any:
    """A matplotlib figure of ``site``: speed colour map, wind arrows (at most ~25 per
    axis), hidden obstacles as dashed circles, axes in m."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x0, x1, y0, y1 = site.extent
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    im = ax.imshow(site.speed(), origin="lower", extent=(x0, x1, y0, y1), cmap="viridis",
                   interpolation="bilinear", vmin=0.0)
    fig.colorbar(im, ax=ax, label="wind speed (m/s)")
    sx, sy = max(1, site.x.size // 25), max(1, site.y.size // 25)
    gx, gy = np.meshgrid(site.x[::sx], site.y[::sy])
    ax.quiver(gx, gy, site.u[::sy, ::sx], site.v[::sy, ::sx], color="white", pivot="mid")
    for hx, hy, r in site.hidden:
        ax.add_patch(plt.Circle((hx, hy), r, fill=False, ls="--", lw=1.5, color="red"))
    ax.set(xlim=(x0, x1), ylim=(y0, y1), xlabel="x (m)", ylabel="y (m)", aspect="equal",
           title=f"{title}  gusts sd {site.gust_sd:g} m/s over {site.gust_time_scale:g} s")
    return fig

"""A suite's cells split over the jobs (shards) of a multirun, and the sharing of the work
between the shards of one sweep.

A group is the cells that share their data (data_groups); shard_cells deals the groups out
to the shards. The shards that one sweep runs share its work (shard_work): a shard runs its own
deal and then takes over, from the end, the groups of the sweep's other shards that none has
begun, so the shards end together (a static deal of the default map left one shard 8% more
work than the other: a grid point's number of trials depends on its verdicts). A group is
claimed before it runs (Claims: a file in the sweep folder, made atomically) and runs only
in the shard that claimed it, so its rows are in one shard's results.csv, a resumed shard
finds them in its own, and which shard ran a group changes no result.
"""
from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf

from bench.kernel import suite_cells
from bench.types import ConfigError

log = logging.getLogger(__name__)

#: The folder of a sweep that holds its groups' claims, one file a group.
CLAIMS = "claims"


def data_groups(cells: list) -> list[list]:
    """A suite's cells in groups that share their data: the same overrides but the method's
    (`method=...`, `method.*`), so the same seeded sequences. Groups in the order they first
    appear, each group's cells in the suite's order."""
    groups: dict[tuple, list] = {}
    for cell in cells:
        groups.setdefault(data_key(cell), []).append(cell)
    return list(groups.values())


def data_key(cell: tuple) -> tuple:
    """What decides a cell's data: its overrides but the method's."""
    return tuple(o for o in cell[0] if o.lstrip("+~").split("=", 1)[0].split(".")[0]
                 != "method")


def group_digest(group: list) -> str:
    """A group's name in the deal and the claims: a digest of its data overrides."""
    return hashlib.blake2b("\n".join(data_key(group[0])).encode(), digest_size=8).hexdigest()


def shard_cells(cells: list, shards, shard) -> list[list]:
    """The groups of cells (data_groups) that job `shard` of a suite split over `shards`
    jobs runs, in the suite's order (all of them when `shard` is None): the groups ordered
    by their digest and dealt out in turn. A grid's groups dealt in the suite's order would
    give a job the same values of its inner axes (every other group of a grid whose last
    axis has 3 values: one shard of the default map had 7% more work than the other); the
    digest's order shares them out like a random one, the same on every run. A group stays
    in one job, which makes its sequences and their completion once.

    Raises ConfigError unless `shards` is an integer from 1 to the number of groups and
    `shard` None or an integer in [0, shards).
    """
    def whole(x) -> bool:
        return isinstance(x, int) and not isinstance(x, bool)

    groups = data_groups(cells)
    if not whole(shards) or not 1 <= shards <= len(groups):
        raise ConfigError(f"suite.shards={shards!r} is not valid; valid: an integer from 1 "
                          f"to {len(groups)} (the suite's datasets: a shard runs every method "
                          "of a dataset)")
    if shard is None:
        return groups
    if not whole(shard) or not 0 <= shard < shards:
        raise ConfigError(f"suite.shard={shard!r} is not valid; valid: an integer from 0 to "
                          f"{shards - 1} (suite.shards={shards})")
    dealt = sorted(range(len(groups)), key=lambda k: (group_digest(groups[k]), k))
    return [groups[k] for k in sorted(dealt[shard::shards])]


def sweep_shards(config: DictConfig) -> tuple[int, list[int]] | None:
    """(suite.shards, the shards the sweep runs) for a multirun of a sharded suite, None for
    any other multirun. Reads the sweep's overrides, so it needs no launcher.

    Raises ConfigError when suite.shards or a swept suite.shard is not valid (see
    shard_cells).
    """
    if config.get("suite") is None:
        return None
    values = {"suite.shards": [config.suite.get("shards", 1)],
              "suite.shard": [config.suite.get("shard")]}
    for override in OverridesParser.create().parse_overrides(list(config.hydra.overrides.task)):
        key = override.key_or_group.lstrip("+~")
        if key in values:
            values[key] = (list(override.sweep_iterator()) if override.is_sweep_override()
                           else [override.value()])
    if len(values["suite.shards"]) != 1:
        raise ConfigError(f"suite.shards takes one value in a sweep, not "
                          f"{','.join(map(str, values['suite.shards']))}; valid: one positive "
                          "integer, with the shards swept as suite.shard")
    (shards,) = values["suite.shards"]
    cells = suite_cells(config.suite)
    for shard in values["suite.shard"]:
        shard_cells(cells, shards, shard)
    run = [s for s in values["suite.shard"] if s is not None]
    return (shards, run) if run else None


class Claims:
    """The claims of a sweep's groups (folder: the sweep's CLAIMS folder) for shard `shard`."""

    def __init__(self, folder: Path, shard: int):
        self.folder, self.shard = Path(folder), shard

    def take(self, group: list) -> bool:
        """Claim a group for this shard: True when it was free or this shard's already (a
        resumed shard), False when another shard holds it. The claim is written whole
        under a name of this shard's and then linked to the group's name: the link is
        atomic and fails when the name exists (also on NFS), so one shard wins a race and
        no claim is ever seen half-written."""
        name = group_digest(group)
        path = self.folder / name
        if not path.exists():
            tmp = self.folder / f".{name}.{self.shard}.{os.getpid()}"
            tmp.write_text(f"{self.shard}\n")
            try:
                os.link(tmp, path)
                return True
            except FileExistsError:
                pass
            finally:
                tmp.unlink()
        return _owner(path) == self.shard


def _owner(path: Path) -> int:
    return int(path.read_text())


def claimed(sweep: Path) -> dict[str, int]:
    """Group digest -> the shard that claimed it, in sweep folder `sweep` (none without
    claims)."""
    return {p.name: _owner(p) for p in (Path(sweep) / CLAIMS).glob("[!.]*")}


def shard_groups(cells: list, shards: int, shard: int, claims: dict[str, int]) -> list[list]:
    """The groups that are `shard`'s in a sweep with `claims` (claimed): those it claimed,
    and those of its deal that no shard claimed."""
    own = {group_digest(g) for g in shard_cells(cells, shards, shard)}
    return [g for g in data_groups(cells)
            if claims.get(d := group_digest(g)) == shard or (d in own and d not in claims)]


@dataclass
class Work:
    """What a job of a suite runs: groups (in order; in a multirun claimed as they are
    reached), cells (every cell among them: checked before the first runs), own (the
    number of cells of its own deal) and dealt (group digest -> the shard it was dealt to,
    for the other shards' groups it may take over)."""

    groups: Iterable[list]
    cells: list
    own: int
    dealt: dict[str, int]

    def taken_from(self, cell: tuple) -> int | None:
        """The shard whose deal the cell's group is, when it is another shard's."""
        return self.dealt.get(group_digest([cell]))


def shard_work(suite: DictConfig) -> Work:
    """What this job of the suite runs: every group (a single run); in a multirun, its deal
    and then the deals of the sweep's other shards from their ends, a group of each in turn,
    each group claimed as it is reached (module doc). A job of a sweep begun before claims
    were kept runs its deal alone: its groups' rows may be in any shard's folder."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    cells, shard, shards = suite_cells(suite), suite.get("shard"), suite.get("shards", 1)
    groups = shard_cells(cells, shards, shard)
    alone = Work(groups, [c for g in groups for c in g], sum(map(len, groups)), {})
    hc = HydraConfig.get()
    if shard is None or hc.mode != RunMode.MULTIRUN:
        return alone
    sweep = Path(hc.sweep.dir)
    if not (sweep / "multirun.yaml").is_file():  # written by Hydra's sweeper before any job
        return alone
    folder = sweep / CLAIMS
    if not folder.is_dir():
        if any(sweep.glob("*/results.csv")):
            log.warning("the shards of %s do not share their work: the sweep began before "
                        "claims were kept", sweep)
            return alone
        folder.mkdir(exist_ok=True)
    _, run = sweep_shards(OmegaConf.load(sweep / "multirun.yaml"))
    deals = {s: shard_cells(cells, shards, s) for s in run if s != shard}
    others = [deals[s][::-1] for s in sorted(deals, key=lambda s: (s < shard, s))]
    taken = [row[k] for k in range(max(map(len, others), default=0))
             for row in others if k < len(row)]
    claims = Claims(folder, shard)
    return Work((g for g in groups + taken if claims.take(g)),
                [c for g in groups + taken for c in g], alone.own,
                {group_digest(g): s for s, deal in deals.items() for g in deal})

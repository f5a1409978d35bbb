"""Which camera model wins where: the map's table and verdicts, its pictures and the claims of docs/map.md."""

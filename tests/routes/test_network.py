"""Road networks: segments, turns, imputation, features, invariants and the SQLite reader."""

from __future__ import annotations

import sqlite3
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mimetic.routes.network import (
    DEFAULT_SPEED_KMH,
    FEATURE_NAMES,
    TURNS,
    Link,
    RoadNetwork,
    build_network,
    classify_turns,
    heading_change_deg,
    parse_spatialite_geometry,
    read_network,
    synthetic_city,
)

PLUS = {0: (0.0, 0.0), 1: (0.0, 100.0), 2: (100.0, 0.0), 3: (0.0, -100.0), 4: (-100.0, 0.0)}


def link(link_id: int, a: int, b: int, direction: int = 0, kind: str = "residential",
         speed: float | None = 40.0, lanes: float | None = 1.0,
         nodes: dict[int, tuple[float, float]] = PLUS) -> Link:
    geometry = np.array([nodes[a], nodes[b]])
    return Link(link_id=link_id, a_node=a, b_node=b, direction=direction,
                length_m=float(np.linalg.norm(geometry[1] - geometry[0])), road_type=kind,
                geometry=geometry, speed_ab=speed, speed_ba=speed, lanes_ab=lanes,
                lanes_ba=lanes)


def plus_network() -> RoadNetwork:
    return build_network([link(1, 4, 0), link(2, 0, 2), link(3, 0, 1), link(4, 0, 3)], PLUS)


def segment(network: RoadNetwork, a: int, b: int) -> int:
    hits = np.flatnonzero((network.node_ids[network.tail] == a)
                          & (network.node_ids[network.head] == b))
    assert hits.size == 1
    return int(hits[0])


def test_turn_classes_and_heading_changes() -> None:
    angles = np.array([0, 29, 31, 90, 121, -31, -90, -121, 180])
    assert classify_turns(angles).tolist() == [0, 0, 1, 1, 3, 2, 2, 4, 3]
    np.testing.assert_allclose(heading_change_deg(np.array([0.0, 0.0, 0.0]),
                                                  np.array([np.pi / 2, -np.pi / 2, np.pi])),
                               [90.0, -90.0, 180.0])


def test_an_intersection_gives_straight_left_right_and_a_dead_end_u_turn() -> None:
    network = plus_network()
    assert network.num_segments == 8  # four two-way links
    west_in = segment(network, 4, 0)  # driving east into the centre
    onward = {int(network.node_ids[network.head[s]]):
              TURNS[network.turn_type[network.offsets[west_in] + k]]
              for k, s in enumerate(network.successors(west_in))}
    assert onward == {2: "straight", 1: "left", 3: "right"}  # no U-turn back west
    east_out = segment(network, 0, 2)  # ends at a dead end: only the U-turn remains
    (back,) = network.successors(east_out)
    assert back == segment(network, 2, 0)
    assert TURNS[network.turn_type[network.offsets[east_out]]] == "hard left"


def test_one_way_links_and_dropped_links() -> None:
    nodes = {**PLUS, 5: (200.0, 0.0)}
    network = build_network([
        link(1, 4, 0, direction=1), link(2, 2, 0, direction=-1, nodes=nodes),
        link(3, 0, 1), link(4, 0, 0), link(5, 2, 5, kind="centroid_connector", nodes=nodes)],
        nodes)
    pairs = {(int(network.node_ids[t]), int(network.node_ids[h]))
             for t, h in zip(network.tail, network.head, strict=True)}
    assert pairs == {(4, 0), (0, 2), (0, 1), (1, 0)}
    with pytest.raises(ValueError, match="link 7: node 9 is not in the nodes table"):
        build_network([replace(link(7, 0, 1), b_node=9)], PLUS)
    with pytest.raises(ValueError, match="link 1: direction expected -1, 0 or 1"):
        build_network([replace(link(1, 0, 1), direction=2)], PLUS)


def test_missing_speeds_and_lanes_come_from_the_road_type() -> None:
    network = build_network([
        link(1, 4, 0, speed=30.0, lanes=1.0), link(2, 0, 2, speed=None, lanes=None),
        link(3, 0, 1, speed=50.0, lanes=None), link(4, 0, 3, kind="primary", speed=None,
                                                  lanes=None)], PLUS)
    by_link = {int(i): (float(s), bool(si), float(n), bool(ni)) for i, s, si, n, ni in zip(
        network.link_id, network.speed_kmh, network.speed_imputed, network.lanes,
        network.lanes_imputed, strict=True)}
    assert by_link[2] == (40.0, True, 1.0, True)  # median of the known residential values
    assert by_link[1] == (30.0, False, 1.0, False)
    assert by_link[4] == (DEFAULT_SPEED_KMH["primary"], True, 2.0, True)  # none known


def test_features_are_length_weighted_bins_and_turn_counts() -> None:
    assert len(FEATURE_NAMES) == 22
    network = synthetic_city(rows=4, cols=4, seed=1)
    features = network.segment_features()
    assert features.shape == (network.num_segments, 17)
    # one road type, one speed bin, one lane group per segment
    np.testing.assert_allclose(features.sum(axis=1), 3 * network.length_m / 1000.0)
    for group in (slice(0, 8), slice(8, 15), slice(15, 17)):
        np.testing.assert_allclose(features[:, group].sum(axis=1), network.length_m / 1000.0)
    turns = network.turn_features()
    assert turns.shape == (network.num_turns, 5)
    np.testing.assert_array_equal(turns.sum(axis=1), 1.0)
    primary = network.road_type == 2
    assert primary.any() and np.all(features[primary, 2] > 0)


def test_the_network_rejects_dangling_and_broken_transitions() -> None:
    network = plus_network()
    fields = {name: getattr(network, name) for name in network.__dataclass_fields__
              if name != "offsets"}
    dangling = dict(fields, turn_to=np.where(np.arange(network.num_turns) == 2,
                                             network.num_segments + 5, network.turn_to))
    with pytest.raises(ValueError, match=r"turn_to\[2\]: dangling transition to segment 13"):
        RoadNetwork(**dangling)
    broken = dict(fields, turn_to=np.roll(network.turn_to, 1))
    with pytest.raises(ValueError, match=r"ends at node .* but segment .* starts at node"):
        RoadNetwork(**broken)
    with pytest.raises(ValueError, match="length_m: expected shape"):
        RoadNetwork(**dict(fields, length_m=network.length_m[:-1]))


def test_subnetworks_renumber_segments_and_keep_only_inner_turns() -> None:
    city = synthetic_city(rows=5, cols=5, seed=2)
    keep = city.node_xy[city.tail, 0] < 300.0
    sub = city.subnetwork(keep)
    assert sub.num_segments == int(keep.sum()) and 0 < sub.num_turns < city.num_turns
    np.testing.assert_array_equal(sub.link_id, city.link_id[keep])
    strong = city.largest_strong_component()
    assert strong.num_segments >= 0.9 * city.num_segments
    assert np.all(np.diff(strong.offsets) > 0)  # everyone can go on
    with pytest.raises(ValueError, match="keep: expected shape"):
        city.subnetwork(keep[:-1])


def test_the_synthetic_city_is_seeded_and_has_the_real_attributes() -> None:
    a, b = synthetic_city(seed=3), synthetic_city(seed=3)
    np.testing.assert_array_equal(a.node_xy, b.node_xy)
    np.testing.assert_array_equal(a.turn_type, b.turn_type)
    assert not np.array_equal(a.node_xy, synthetic_city(seed=4).node_xy)
    assert set(np.unique(a.road_type)) == {1, 2, 6}  # trunk, primary, residential
    assert 0 < a.speed_imputed.mean() < 1 and 0 < a.lanes_imputed.mean() < 1
    assert len(np.unique(a.turn_type)) >= 3
    with pytest.raises(ValueError, match="rows, cols: expected >= 2"):
        synthetic_city(rows=1)


# ------------------------------------------------------------------ SpatiaLite and SQLite
def blob(points: list[tuple[float, float]]) -> bytes:
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    header = struct.pack("<BBi4dB", 0x00, 0x01, 4326, min(xs), min(ys), max(xs), max(ys),
                         0x7C)
    if len(points) == 1:
        body = struct.pack("<i2d", 1, *points[0])
    else:
        body = struct.pack("<ii", 2, len(points)) + struct.pack(
            f"<{2 * len(points)}d", *[c for p in points for c in p])
    return header + body + b"\xfe"


def test_spatialite_points_and_linestrings_parse_and_bad_blobs_are_named() -> None:
    np.testing.assert_allclose(parse_spatialite_geometry(blob([(-71.3, -29.9)])),
                               [[-71.3, -29.9]])
    line = [(-71.3, -29.9), (-71.31, -29.91), (-71.32, -29.9)]
    np.testing.assert_allclose(parse_spatialite_geometry(blob(line)), line)
    with pytest.raises(ValueError, match="links\\[3\\]: not a SpatiaLite geometry"):
        parse_spatialite_geometry(b"\x00\x01junk", "links[3]")
    truncated = blob(line)[:-20] + b"\xfe"
    with pytest.raises(ValueError, match="truncated LINESTRING of 3 points"):
        parse_spatialite_geometry(truncated)


def write_database(path: Path) -> None:
    lonlat = {1: (-71.25, -29.95), 2: (-71.24, -29.95), 3: (-71.24, -29.94)}
    connection = sqlite3.connect(path)
    connection.execute("CREATE TABLE nodes (node_id INTEGER, geometry BLOB)")
    connection.execute("CREATE TABLE links (link_id INTEGER, a_node INTEGER, b_node INTEGER, "
                       "direction INTEGER, distance REAL, modes TEXT, link_type TEXT, "
                       "speed_ab REAL, speed_ba REAL, lanes_ab REAL, lanes_ba REAL, "
                       "geometry BLOB)")
    for node, point in lonlat.items():
        connection.execute("INSERT INTO nodes VALUES (?, ?)", (node, blob([point])))
    rows = [(10, 1, 2, 0, 966.0, "ct", "primary", 60, 60, 2, 2),
            (11, 2, 3, 1, 1112.0, "ct", "residential", None, None, None, None),
            (12, 3, 1, 0, 1470.0, "w", "residential", None, None, None, None)]  # not for cars
    for row in rows:
        connection.execute("INSERT INTO links VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                           (*row, blob([lonlat[row[1]], lonlat[row[2]]])))
    connection.commit()
    connection.close()


def test_read_network_reads_car_links_from_an_aequilibrae_database(tmp_path: Path) -> None:
    path = tmp_path / "project_database.sqlite"
    write_database(path)
    network = read_network(path)
    assert network.num_segments == 3  # link 10 both ways, link 11 one way, 12 is not for cars
    assert sorted(network.link_id.tolist()) == [10, 10, 11]
    # 0.01 deg of longitude at 29.95 S is about 964 m
    gap = np.linalg.norm(network.node_xy[0] - network.node_xy[1])
    assert gap == pytest.approx(964.0, rel=0.01)
    with pytest.raises(FileNotFoundError, match="no such road network database"):
        read_network(tmp_path / "missing.sqlite")
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(ValueError, match=r"junk\.sqlite: not an aequilibrae network database"):
        read_network(tmp_path / "junk.sqlite")

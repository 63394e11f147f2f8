from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from acord_bench.scenarios.gen3 import (
    BRUSH_TIP_LINK,
    JOINT_LIMITS,
    JOINT_NAMES,
    TOOL_FLANGE_LINK,
    VELOCITY_LIMITS,
    BrushGeometry,
    gen3_urdf,
    write_gen3_urdf,
)


@pytest.fixture
def client() -> Iterator[int]:
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(physicsClientId=cid)


def _load(cid: int, brush: BrushGeometry | None = None) -> tuple[int, dict[str, int]]:
    body = p.loadURDF(str(write_gen3_urdf(brush=brush)), useFixedBase=True, physicsClientId=cid)
    links = {}
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        links[p.getJointInfo(body, j, physicsClientId=cid)[12].decode()] = j
    return body, links


def _frame(cid: int, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
    state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)
    rot = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    return np.array(state[4]), rot


def test_flange_height_at_zero_pose(client: int) -> None:
    body, links = _load(client)
    pos, rot = _frame(client, body, links[TOOL_FLANGE_LINK])
    assert pos[2] == pytest.approx(1.187, abs=1e-3)
    # Straight up, flange facing up.
    assert np.hypot(pos[0], pos[1]) < 0.03
    assert rot[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)


def test_seven_movable_joints_with_kinova_limits(client: int) -> None:
    body, _ = _load(client)
    movable = []
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        if info[2] != p.JOINT_FIXED:
            movable.append(info)
    assert [m[1].decode() for m in movable] == list(JOINT_NAMES)
    for info, limits, vmax in zip(movable, JOINT_LIMITS, VELOCITY_LIMITS, strict=True):
        assert info[2] == p.JOINT_REVOLUTE
        assert info[11] == pytest.approx(vmax)
        if limits is None:
            assert info[8] > info[9]  # PyBullet's mark of a continuous joint
        else:
            assert (info[8], info[9]) == pytest.approx(limits)
    assert [m[10] for m in movable] == pytest.approx([39.0] * 4 + [9.0] * 3)

    root = ET.fromstring(gen3_urdf())
    joints = {j.get("name"): j for j in root.iter("joint")}
    kinds = {name: j.get("type") for name, j in joints.items()}
    for name in JOINT_NAMES:
        axis = joints[name].find("axis")
        assert axis is not None and axis.get("xyz") == "0 0 1"
    assert [kinds[n] for n in JOINT_NAMES] == [
        "continuous",
        "revolute",
        "continuous",
        "revolute",
        "continuous",
        "revolute",
        "continuous",
    ]


def test_link_masses_follow_kinova(client: int) -> None:
    # A fixed base reads as mass 0, so load this one free.
    body = p.loadURDF(str(write_gen3_urdf()), physicsClientId=client)
    masses = [p.getDynamicsInfo(body, link, physicsClientId=client)[0] for link in range(-1, 7)]
    assert masses == pytest.approx([1.697, 1.377, 1.164, 1.164, 0.930, 0.678, 0.678, 0.501])


@pytest.mark.parametrize("brush", [BrushGeometry(), BrushGeometry(handle_length=0.12)])
def test_brush_tip_along_flange_z(client: int, brush: BrushGeometry) -> None:
    body, links = _load(client, brush)
    q = [0.3, 0.9, 3.0, -1.7, 0.2, -0.6, 0.4]
    for j, angle in enumerate(q):
        p.resetJointState(body, j, angle, physicsClientId=client)
    flange, rot = _frame(client, body, links[TOOL_FLANGE_LINK])
    tip, tip_rot = _frame(client, body, links[BRUSH_TIP_LINK])
    assert tip == pytest.approx(flange + brush.flange_to_tip * rot[:, 2], abs=1e-6)
    assert tip_rot == pytest.approx(rot, abs=1e-6)


def test_brush_geometry() -> None:
    brush = BrushGeometry()
    assert brush.tuft_length == 0.022 and brush.tuft_radius == 0.004
    assert brush.flange_to_tip == pytest.approx(
        brush.handle_length + brush.ferrule_length + brush.tuft_length
    )
    with pytest.raises(ValueError, match="handle_length"):
        BrushGeometry(handle_length=0.0)


def test_tuft_is_visual_only_and_tip_massless(client: int) -> None:
    body, links = _load(client)
    assert p.getCollisionShapeData(body, links["brush_tuft"], physicsClientId=client) == ()
    assert p.getCollisionShapeData(body, links["brush_handle"], physicsClientId=client)
    assert p.getDynamicsInfo(body, links[BRUSH_TIP_LINK], physicsClientId=client)[0] == 0.0


def test_write_caches_per_process_and_writes_given_path(tmp_path: Path) -> None:
    first = write_gen3_urdf()
    assert write_gen3_urdf() == first
    other = write_gen3_urdf(brush=BrushGeometry(handle_length=0.08))
    assert other != first
    target = write_gen3_urdf(tmp_path / "sub" / "gen3.urdf")
    assert target.read_text(encoding="utf-8") == first.read_text(encoding="utf-8")

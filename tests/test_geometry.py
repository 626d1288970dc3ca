"""One builder for a model's visual and collision geometry (pinodual.models.geometry).

The viewer's visual geometry and the distance constraint's collision geometry come
from :func:`build_geometry`; each is checked against Pinocchio's own URDF parser on
the same file (meshes found through the package folders), and a merged model's
geometry against each arm's own, placed where ``from_arms`` put the arm.
"""

import numpy as np
import pinocchio as pin
import pytest

from pinodual import DualArm, ModelError, VisualizationError
from pinodual.control.constraints import collision_model
from pinodual.models.geometry import build_geometry
from pinodual.models.loading import package_dirs
from pinodual.viz import Recorder

KINDS = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION}


@pytest.fixture(scope="module")
def presets():
    return {name: DualArm.preset(name) for name in ("baxter", "panda-pair")}


def _objects(geometry):
    """Per object: name, parent joint and frame, mesh file, scale, placement."""
    return [(o.name, int(o.parentJoint), int(o.parentFrame), str(o.meshPath),
             tuple(np.asarray(o.meshScale)), o.placement.homogeneous.tolist())
            for o in geometry.geometryObjects]


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_geometry_of_a_urdf_is_pinocchios_own(presets, kind):
    """The real Baxter: the same objects as Pinocchio's parser finds through package_dirs."""
    arm = presets["baxter"]
    own = pin.buildGeomFromUrdf(arm.model, str(arm.urdf_path), KINDS[kind],
                                package_dirs=[str(d) for d in package_dirs()])
    built = build_geometry(arm, kind)
    assert built.ngeoms == own.ngeoms > 10
    assert any(o.meshPath for o in own.geometryObjects)
    assert _objects(built) == _objects(own)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_merged_geometry_sits_where_each_arms_own_does(presets, kind):
    """panda-pair: each object's world placement [m] is the arm's own, moved by its placement."""
    arm = presets["panda-pair"]
    q = arm.q0 + 0.1 * np.sin(np.arange(arm.nq))
    merged = build_geometry(arm, kind)
    data, gdata = arm.model.createData(), pin.GeometryData(merged)
    pin.framesForwardKinematics(arm.model, data, q)
    pin.updateGeometryPlacements(arm.model, data, merged, gdata)
    seen = 0
    for part in arm.parts:
        single = pin.buildModelFromUrdf(str(part.urdf_path))
        own = pin.buildGeomFromUrdf(single, str(part.urdf_path), KINDS[kind],
                                    package_dirs=[str(d) for d in package_dirs()])
        qs = np.array(part.q_ref, dtype=float)
        for j in range(1, single.njoints):
            name = part.prefix + single.names[j]
            if arm.model.existJointName(name):
                jm = arm.model.getJointId(name)
                qs[single.joints[j].idx_q] = q[arm.model.joints[jm].idx_q]
        sdata, sgdata = single.createData(), pin.GeometryData(own)
        pin.framesForwardKinematics(single, sdata, qs)
        pin.updateGeometryPlacements(single, sdata, own, sgdata)
        for i, obj in enumerate(own.geometryObjects):
            gid = merged.getGeometryId(part.prefix + obj.name)
            assert gid < merged.ngeoms, obj.name
            np.testing.assert_allclose(gdata.oMg[gid].homogeneous,
                                       (part.placement * sgdata.oMg[i]).homogeneous,
                                       atol=1e-12)
            assert merged.geometryObjects[gid].meshPath == obj.meshPath
            seen += 1
    assert seen == merged.ngeoms > 10


def test_collision_geometry_of_a_generated_model_is_its_visual_geometry():
    """A DH model gives its shapes as <visual> only: the collision geometry is those."""
    arm = DualArm.baxter()
    assert pin.buildGeomFromUrdfString(arm.model, arm.urdf.decode(),
                                       pin.GeometryType.COLLISION).ngeoms == 0
    visual = build_geometry(arm, "visual")
    assert visual.ngeoms > 10
    assert _objects(build_geometry(arm, "collision")) == _objects(visual)


@pytest.mark.parametrize("name", ["baxter", "panda-pair"])
def test_the_viewer_and_the_distance_constraint_share_the_builder(presets, name):
    """Recorder's visual geometry and collision_model are build_geometry's, object for object."""
    arm = presets[name]
    assert _objects(Recorder(arm).viz.visual_model) == _objects(build_geometry(arm, "visual"))
    assert _objects(collision_model(arm)) == _objects(build_geometry(arm, "collision"))


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("error", [ModelError, VisualizationError])
def test_a_geometry_pinocchio_refuses_is_one_line_of_the_callers_class(kind, error):
    arm = DualArm.baxter()
    bad = arm.urdf.decode().replace('<origin xyz="0.0 0.0 -0.01"',
                                    '<origin xyz="nan 0.0 -0.01"', 1)
    assert bad != arm.urdf.decode()
    with pytest.raises(error) as info:
        build_geometry(arm, kind, urdf=bad, error=error)
    assert type(info.value) is error
    assert str(info.value).startswith(f"the model's URDF: the {kind} geometry: the URDF "
                                      "parser refused it: Unable to parse component [nan]")
    assert "\n" not in str(info.value)


def test_no_urdf_to_build_from():
    arm = DualArm.baxter()
    with pytest.raises(VisualizationError, match=r"^this model has no URDF text and no arm "
                                                 r"parts to take the visual geometry from$"):
        build_geometry(DualArm(arm.model), "visual", error=VisualizationError)
    with pytest.raises(ModelError, match=r"^a plain model needs its URDF text or file for its "
                                         r"collision geometry$"):
        build_geometry(arm.model, "collision")


def test_a_plain_model_reads_its_urdf_file(presets, tmp_path):
    arm = presets["baxter"]
    assert _objects(build_geometry(arm.model, "visual", urdf_path=arm.urdf_path)) == \
        _objects(build_geometry(arm, "visual"))
    with pytest.raises(ModelError, match=r"none\.urdf: "):
        build_geometry(arm.model, "visual", urdf_path=tmp_path / "none.urdf")

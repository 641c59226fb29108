"""The asset catalogue: minimum contents, validation errors that name the entry, user assets."""

import numpy as np
import pytest

from gcmp.data_gen.catalogue import PLAIN, Catalogue
from gcmp.errors import ConfigError, GcmpError

CUBE_OBJ = """\
v -0.02 -0.02 0
v 0.02 -0.02 0
v 0.02 0.02 0
v -0.02 0.02 0
v -0.02 -0.02 0.03
v 0.02 -0.02 0.03
v 0.02 0.02 0.03
v -0.02 0.02 0.03
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
"""


def test_builtin_catalogue_has_the_required_assets(catalogue):
    shapes = [a for a in catalogue.assets.values() if a.kind == "shape"]
    objects = [a for a in catalogue.assets.values() if a.kind == "object"]
    assert len(shapes) >= 20 and len(objects) >= 10
    for name in ("block", "cylinder", "sphere", "bowl", "star", "heart", "hexagon", "pentagon", "triangle",
                 "cross", "diamond", "ring", "l_block", "pan", "letter_A", "letter_E", "letter_T"):
        assert catalogue.assets[name].kind == "shape"
    for name in ("cup", "apple", "banana", "bottle", "hammer", "screwdriver", "knife", "book", "spoon"):
        asset = catalogue.assets[name]
        assert asset.category != "shape" and asset.facts
    assert "can_cut" in catalogue.assets["knife"].facts and "edible" in catalogue.assets["banana"].facts
    assert catalogue.assets["banana"].colors[0] == "yellow"
    assert len(catalogue.colors) >= 10
    assert catalogue.textures[0] == PLAIN
    assert {"stripes", "polka_dot", "checker", "swirl", "wood", "granite"} <= set(catalogue.textures)
    assert set(catalogue.sizes) == {"small", "large"} and catalogue.sizes["small"] < catalogue.sizes["large"]
    assert list(catalogue.assets) == sorted(catalogue.assets)


def test_asset_meshes_are_valid_and_recentred(catalogue):
    for name, asset in catalogue.assets.items():
        meshes = catalogue.meshes(name)
        verts = np.concatenate([m.vertices for m, _ in meshes])
        assert abs(verts[:, 2].min()) < 1e-9, name
        assert np.allclose((verts[:, :2].min(0) + verts[:, :2].max(0)) / 2, 0, atol=1e-9), name
        assert asset.footprint == pytest.approx(np.hypot(verts[:, 0], verts[:, 1]).max())
        for mesh, role in meshes:
            assert mesh.faces.max() < len(mesh.vertices) and len(mesh.uvs) == len(mesh.vertices)
            assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0)
            assert role is None or role in catalogue.colors


def _write(tmp_path, text, name="extra.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, words",
    [
        ("assets:\n  thing:\n    kind: shape\n    colors: [red, mauve]\n    parts: [{box: [0.01, 0.01, 0.01]}]\n", ["thing", "mauve"]),
        ("assets:\n  thing:\n    kind: shape\n    colors: []\n    parts: [{box: [0.01, 0.01, 0.01]}]\n", ["thing", "colors"]),
        ("assets:\n  thing:\n    kind: shape\n    parts: []\n", ["thing", "parts"]),
        ("assets:\n  block:\n    kind: shape\n    parts: [{box: [0.01, 0.01, 0.01]}]\n", ["block", "already defined"]),
        ("assets:\n  thing:\n    kind: shape\n    parts: [{box: [0.01, 0.01, 0.01]}]\n  thing:\n    kind: shape\n    parts: [{box: [0.01, 0.01, 0.01]}]\n", ["duplicate", "thing"]),
        ("assets:\n  thing:\n    kind: object\n    parts: [{box: [0.01, 0.01, 0.01]}]\n", ["thing", "category"]),
        ("assets:\n  thing:\n    kind: shape\n    parts: [{box: [0.01, 0.01, 0.01], color: mauve}]\n", ["thing", "part 0", "mauve"]),
        ("assets:\n  thing:\n    kind: shape\n    parts: [{sphere: {radius: 0.01}, box: [0.01, 0.01, 0.01]}]\n", ["thing", "part 0"]),
        ("assets:\n  thing:\n    kind: shape\n    parts: [{cylinder: {radius: 0.01}}]\n", ["thing", "part 0", "half_height"]),
        ("colors:\n  red: [1, 0, 0]\n", ["red", "already defined"]),
        ("colors:\n  mauve: [1.5, 0, 0]\n", ["mauve"]),
    ],
)
def test_bad_entries_name_the_entry_and_file(tmp_path, text, words):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        Catalogue.load(extra=[path])
    message = str(err.value)
    assert str(path) in message
    for word in words:
        assert word in message


def test_missing_and_non_mesh_files_name_the_file(tmp_path):
    entry = "assets:\n  gadget:\n    kind: object\n    category: tool\n    parts: [{{file: {file}}}]\n"
    with pytest.raises(GcmpError, match="nothere.obj"):
        Catalogue.load(extra=[_write(tmp_path, entry.format(file="nothere.obj"))])
    (tmp_path / "garbage.obj").write_text("this is not\na mesh at all\n")
    with pytest.raises(GcmpError, match="garbage.obj"):
        Catalogue.load(extra=[_write(tmp_path, entry.format(file="garbage.obj"), "b.yaml")])
    (tmp_path / "garbage.stl").write_bytes(b"\x00" * 40)
    with pytest.raises(GcmpError, match="garbage.stl"):
        Catalogue.load(extra=[_write(tmp_path, entry.format(file="garbage.stl"), "c.yaml")])
    (tmp_path / "notes.txt").write_text("v 0 0 0\n")
    with pytest.raises(GcmpError, match="notes.txt"):
        Catalogue.load(extra=[_write(tmp_path, entry.format(file="notes.txt"), "d.yaml")])


def test_user_asset_from_obj_loads_and_renders(tmp_path):
    from gcmp.data_gen.render import RenderConfig, SceneRenderer
    from gcmp.data_gen.scene import CameraSpec, LightSpec, ObjectSpec, SceneSpec

    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "crate.obj").write_text(CUBE_OBJ)
    path = _write(tmp_path, (
        "colors:\n  teal: [0.0, 0.5, 0.5]\n"
        "assets:\n  crate:\n    kind: object\n    category: container\n    facts: [holds_things]\n"
        "    colors: [teal, red]\n    textures: [plain, stripes]\n    parts:\n      - file: meshes/crate.obj\n        scale: 1.5\n"
    ))
    cat = Catalogue.load(extra=[path])
    crate = cat.assets["crate"]
    assert crate.category == "container" and crate.facts == ("holds_things",) and crate.colors == ("teal", "red")
    assert crate.footprint == pytest.approx(0.03 * np.sqrt(2)) and crate.height == pytest.approx(0.045)
    spec = SceneSpec(
        objects=(ObjectSpec("crate", "teal", "stripes", "large", 0.0, 0.0, 0.0),),
        camera=CameraSpec(0.5, 60.0, -90.0, (0.0, 0.0, 0.0), 45.0),
        light=LightSpec(0.0, 70.0, 1.5, 0.7, 0.3),
        table_texture="granite", table_size=(2.0, 2.0), drop_height=0.002, settle_steps=20,
    )
    with SceneRenderer(RenderConfig(width=96, height=96, shadow_size=512), cat) as renderer:
        out = renderer.render(spec)
    obj = out.graph.objects[0]
    assert obj.name == "crate" and obj.referable and obj.visible_pixels > 200
    teal = out.image[int(obj.point[1]), int(obj.point[0])].astype(int)
    assert teal[1] > teal[0] + 20 and teal[2] > teal[0] + 20  # teal-ish where the crate is


def test_one_meaning_per_word_in_the_builtin_lexicon(catalogue):
    from gcmp.data_gen.lexicon import with_catalogue, word_clashes
    from gcmp.data_gen.templates import load_templates

    # the open tray has its own word; things people use have their category and facts
    assert catalogue.assets["tray"].shape == "tray" and "container" not in catalogue.assets
    assert all(a.shape != "container" for a in catalogue.assets.values())
    assert (catalogue.assets["pan"].category, catalogue.assets["pan"].facts) == ("utensil", ("for_cooking",))
    assert catalogue.assets["bowl"].category == "container" and "holds_liquid" in catalogue.assets["bowl"].facts
    assert word_clashes(with_catalogue(load_templates().vocab, catalogue), catalogue) == []


@pytest.mark.parametrize("entry, words", [
    ("shape: fruit\n    kind: shape", ["vase", "shape 'fruit' is already the category 'fruit'"]),
    ("category: bowl\n    kind: object", ["vase", "category 'bowl' is already the shape 'bowl'"]),
    ("facts: [block]\n    category: tool\n    kind: object", ["vase", "fact 'block' is already the shape 'block'"]),
])
def test_a_user_asset_with_a_clashing_word_names_the_entry(tmp_path, entry, words):
    path = _write(tmp_path, f"assets:\n  vase:\n    {entry}\n    parts: [{{box: [0.01, 0.01, 0.01]}}]\n")
    with pytest.raises(ConfigError) as err:
        Catalogue.load(extra=[path])
    message = str(err.value)
    assert message.startswith(f"{path}: asset 'vase'") and "\n" not in message
    for word in words:
        assert word in message


def test_a_template_word_that_names_a_shape_and_a_category_is_refused(tmp_path, catalogue):
    import yaml

    from gcmp.data_gen.expressions import ExpressionEngine
    from gcmp.data_gen.templates import DEFAULT_TEMPLATES

    data = yaml.safe_load(DEFAULT_TEMPLATES.read_text())
    data["words"]["category"]["tool"] = ["tool", "ball"]  # "ball" is the sphere's synonym
    path = tmp_path / "templates.yaml"
    path.write_text(yaml.safe_dump(data))
    ExpressionEngine(templates_path=path)  # without the catalogue nothing is checked
    with pytest.raises(GcmpError, match=r"word 'ball' names the shape 'sphere' of asset 'sphere' .* and the category 'tool'"):
        ExpressionEngine(templates_path=path, catalogue=catalogue)

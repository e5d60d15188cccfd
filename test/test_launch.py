"""The launch files of launch/ (colcon installs them to share/promp_predictor/launch).

``launch`` and ``launch_ros`` cannot be installed here, so no launch file is run. The XML files
are read as Jazzy's launch XML reads them (tags, attributes, ``$(var)`` and
``$(find-pkg-share)``); the Python ones run their ``generate_launch_description`` against
stand-ins of the ``launch`` and ``launch_ros`` classes they use, with Jazzy's signatures, which
record every argument. Either gives a ``Launch``: the declared arguments and the nodes, resolved
with the arguments' defaults or given values. That is checked against the package (setup.py's
executables, the parameter files and the schema's names, the pose remap), and the XML and Python
variants of each file must give the same one.
"""

from __future__ import annotations

import ast
import contextlib
import os
import re
import sys
import types
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from unittest import mock

import pytest
import yaml
from rclpy.expand_topic_name import expand_topic_name
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name

from promp_predictor.constants import NODE_NAME, POSE_TOPIC
from promp_predictor.core.params import PARAMS, ROS_OWN
from promp_predictor.online.param_file import load_params

REPO = Path(__file__).resolve().parents[1]
LAUNCH_DIR = REPO / "launch"
PACKAGE = "promp_predictor"
LIFECYCLE_EXECUTABLE = "lifecycle_node"
# Parameters of the nodes outside the schema: ROS's own (all boolean) and the lifecycle node's.
BOOL_PARAMS = {**dict.fromkeys(ROS_OWN, ()), "autostart": (LIFECYCLE_EXECUTABLE,)}
POSE_REMAPS = {POSE_TOPIC, POSE_TOPIC.removeprefix("~/")}


@dataclass(frozen=True)
class Argument:
    """A declared launch argument."""

    default: str | None
    description: str | None
    choices: tuple[str, ...] | None


@dataclass(frozen=True)
class NodeSpec:
    """A node as launch would start it: everything resolved."""

    action: str  # node, or lifecycle_node (launch_ros' LifecycleNode)
    package: str
    executable: str
    name: str
    namespace: str  # absolute, as launch_ros makes it
    param_files: tuple[Path, ...]
    params: tuple[tuple[str, object], ...]  # the inline ones, after the files
    remaps: tuple[tuple[str, str], ...]
    output: str | None

    @property
    def fqn(self) -> str:
        return self.namespace.rstrip("/") + "/" + self.name


@dataclass(frozen=True)
class Launch:
    arguments: dict[str, Argument]
    nodes: tuple[NodeSpec, ...]


@dataclass
class Context:
    """The launch arguments' values so far and where each package's share directory is."""

    args: dict[str, str]
    shares: dict[str, Path]


def typed(text: str, value_type: type | None, what: str) -> object:
    """A parameter value from its text as launch_ros types it: str as it is, others by YAML's
    rules (an empty text is the empty string), checked against ``value_type``."""
    if value_type is str:
        return text
    value = yaml.safe_load(text) if text else ""
    wanted = {None: (bool, int, float, str), float: (int, float)}.get(value_type, (value_type,))
    ok = type(value) in wanted
    assert ok, f"{what}: {text!r} is not a {value_type.__name__ if value_type else 'value'}"
    return float(value) if value_type is float else value


def absolute_namespace(ns: str) -> str:
    return ("/" + ns.strip("/")) if ns.strip("/") else "/"


# ----- stand-ins of launch and launch_ros (Jazzy's signatures)


class Substitution:
    def perform(self, ctx: Context) -> str:
        raise NotImplementedError


def text_of(value: object, ctx: Context) -> str:
    """A text, a substitution or a list of them, resolved."""
    if isinstance(value, str):
        return value
    if isinstance(value, Substitution):
        return value.perform(ctx)
    if isinstance(value, list | tuple):
        return "".join(text_of(part, ctx) for part in value)
    raise AssertionError(f"not a text or substitution: {value!r}")


class LaunchConfiguration(Substitution):
    def __init__(self, variable_name: str, *, default: object = None) -> None:
        self.name, self.default = variable_name, default

    def perform(self, ctx: Context) -> str:
        if self.name in ctx.args:
            return ctx.args[self.name]
        assert self.default is not None, f"launch argument {self.name!r} is not declared"
        return text_of(self.default, ctx)


class PathJoinSubstitution(Substitution):
    def __init__(self, substitutions: list) -> None:
        self.parts = list(substitutions)

    def perform(self, ctx: Context) -> str:
        return os.path.join(*(text_of(part, ctx) for part in self.parts))


class FindPackageShare(Substitution):
    def __init__(self, package: object) -> None:
        self.package = package

    def perform(self, ctx: Context) -> str:
        package = text_of(self.package, ctx)
        assert package in ctx.shares, f"no package {package!r}"
        return str(ctx.shares[package])


class LaunchDescription:
    def __init__(self, initial_entities: list | None = None, *,
                 deprecated_reason: str | None = None) -> None:
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument:
    def __init__(self, name: str, *, default_value: object = None,
                 description: str | None = None, choices: list[str] | None = None,
                 condition: object = None) -> None:
        self.name, self.default, self.description = name, default_value, description
        self.choices = None if choices is None else tuple(choices)


# launch.actions.ExecuteProcess's keyword arguments (and ExecuteLocal's and Action's), which
# Node passes on
PROCESS_KWARGS = frozenset({
    "prefix", "cwd", "env", "additional_env", "shell", "sigterm_timeout", "sigkill_timeout",
    "emulate_tty", "output", "output_format", "cached_output", "log_cmd", "on_exit", "respawn",
    "respawn_delay", "respawn_max_retries", "condition"})


class Node:
    def __init__(self, *, executable: object, package: object = None, name: object = None,
                 namespace: object = None, exec_name: object = None,
                 parameters: list | None = None, remappings: list | None = None,
                 ros_arguments: list | None = None, arguments: list | None = None,
                 **kwargs: object) -> None:
        unknown = set(kwargs) - PROCESS_KWARGS
        assert not unknown, f"Node() takes no {unknown}"
        self.kwargs = {"executable": executable, "package": package, "name": name,
                       "namespace": namespace, "parameters": parameters or [],
                       "remappings": remappings or [], **kwargs}


class LifecycleNode(Node):
    def __init__(self, *, name: object, namespace: object, **kwargs: object) -> None:
        super().__init__(name=name, namespace=namespace, **kwargs)


class ParameterValue:
    def __init__(self, value: object, *, value_type: type | None = None) -> None:
        self.value, self.value_type = value, value_type


def fake_modules() -> dict[str, types.ModuleType]:
    """``launch`` and ``launch_ros`` with the stand-ins above."""
    contents = {
        "launch": {"LaunchDescription": LaunchDescription},
        "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration,
                                 "PathJoinSubstitution": PathJoinSubstitution},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Node, "LifecycleNode": LifecycleNode},
        "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
        "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
    }
    modules = {}
    for name, attributes in contents.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        module.__path__ = []  # a package, so that its submodules import
        modules[name] = module
    return modules


# ----- the two readers


def declare(arguments: dict[str, Argument], ctx: Context, name: str, argument: Argument,
            given: dict[str, str]) -> None:
    """One declared argument: its value in ``ctx`` (given, else the default), checked."""
    assert name not in arguments, f"argument {name} declared twice"
    arguments[name] = argument
    assert name in given or argument.default is not None, f"argument {name} has no default"
    value = given.get(name, argument.default)
    assert argument.choices is None or value in argument.choices, f"{name}:={value}"
    ctx.args[name] = value


def python_node(node: Node, ctx: Context) -> NodeSpec:
    kw = node.kwargs
    files, params = [], {}
    for entry in kw["parameters"]:
        if not isinstance(entry, dict):  # a file: a path, a substitution or a list of them
            files.append(Path(str(entry) if isinstance(entry, Path) else text_of(entry, ctx)))
            continue
        for key, value in entry.items():
            name = text_of(key, ctx)
            if isinstance(value, ParameterValue):
                params[name] = typed(text_of(value.value, ctx), value.value_type, name)
            elif isinstance(value, bool | int | float):
                params[name] = value
            else:
                params[name] = typed(text_of(value, ctx), None, name)
    return NodeSpec(
        action="lifecycle_node" if isinstance(node, LifecycleNode) else "node",
        package=text_of(kw["package"], ctx), executable=text_of(kw["executable"], ctx),
        name=text_of(kw["name"], ctx), namespace=absolute_namespace(
            text_of(kw["namespace"], ctx) if kw["namespace"] is not None else ""),
        param_files=tuple(files), params=tuple(params.items()),
        remaps=tuple((text_of(a, ctx), text_of(b, ctx)) for a, b in kw["remappings"]),
        output=None if kw.get("output") is None else text_of(kw["output"], ctx))


def read_python(path: Path, given: dict[str, str], shares: dict[str, Path]) -> Launch:
    """``generate_launch_description()`` of a Python launch file, with the stand-ins."""
    module = types.ModuleType(path.name.replace(".", "_"))
    module.__file__ = str(path)
    with mock.patch.dict(sys.modules, fake_modules()):  # compiled here: no __pycache__ there
        exec(compile(path.read_text(), str(path), "exec"), module.__dict__)
        description = module.generate_launch_description()
    assert isinstance(description, LaunchDescription), path
    ctx, arguments, nodes = Context({}, shares), {}, []
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            default = None if entity.default is None else text_of(entity.default, ctx)
            declare(arguments, ctx, entity.name,
                    Argument(default, entity.description, entity.choices), given)
        else:
            assert isinstance(entity, Node), f"{path.name}: unexpected {entity!r}"
            nodes.append(python_node(entity, ctx))
    assert not set(given) - set(arguments), f"{path.name} does not declare {set(given)}"
    return Launch(arguments, tuple(nodes))


SUBSTITUTION = re.compile(r"\$\(([\w-]+)\s+([^)\s]+)\)")


def xml_text(text: str, ctx: Context) -> str:
    """An XML attribute with its ``$(var NAME)`` and ``$(find-pkg-share PKG)`` resolved."""
    def one(match: re.Match) -> str:
        kind, value = match.groups()
        if kind == "var":
            assert value in ctx.args, f"launch argument {value!r} is not declared"
            return ctx.args[value]
        assert kind == "find-pkg-share", f"substitution {kind} is unknown to this test"
        return FindPackageShare(value).perform(ctx)
    out = SUBSTITUTION.sub(one, text)
    assert "$(" not in out, f"unresolved substitution in {text!r}"
    return out


def attributes(element: ET.Element, allowed: set[str], required: set[str]) -> dict[str, str]:
    """The element's attributes, none unknown (launch XML refuses them), the required there."""
    got = dict(element.attrib)
    assert not set(got) - allowed, f"<{element.tag}> has unknown {set(got) - allowed}"
    assert required <= set(got), f"<{element.tag}> lacks {required - set(got)}"
    return got


XML_TYPES = {"str": str, "bool": bool, "int": int, "float": float, "yaml": None}
NODE_ATTRIBUTES = {"pkg", "exec", "name", "namespace", "output", "exec_name", "args",
                   "ros_args", "respawn", "respawn_delay", "emulate_tty", "launch-prefix"}


def xml_node(element: ET.Element, ctx: Context) -> NodeSpec:
    at = attributes(element, NODE_ATTRIBUTES, {"exec"})
    files, params, remaps = [], {}, []
    for child in element:
        if child.tag == "param" and "from" in child.attrib:
            files.append(Path(xml_text(attributes(child, {"from"}, {"from"})["from"], ctx)))
        elif child.tag == "param":
            p = attributes(child, {"name", "value", "type"}, {"name", "value"})
            name = xml_text(p["name"], ctx)
            assert p.get("type", "yaml") in XML_TYPES, f"param {name}: type {p['type']}"
            params[name] = typed(xml_text(p["value"], ctx), XML_TYPES[p.get("type", "yaml")],
                                 name)
        else:
            assert child.tag == "remap", f"<node> has unknown <{child.tag}>"
            r = attributes(child, {"from", "to"}, {"from", "to"})
            remaps.append((xml_text(r["from"], ctx), xml_text(r["to"], ctx)))
    return NodeSpec(
        action="node", package=xml_text(at.get("pkg", ""), ctx),
        executable=xml_text(at["exec"], ctx), name=xml_text(at.get("name", ""), ctx),
        namespace=absolute_namespace(xml_text(at.get("namespace", ""), ctx)),
        param_files=tuple(files), params=tuple(params.items()), remaps=tuple(remaps),
        output=None if "output" not in at else xml_text(at["output"], ctx))


def read_xml(path: Path, given: dict[str, str], shares: dict[str, Path]) -> Launch:
    """A launch XML file, read as launch_xml reads it (the tags used here)."""
    root = ET.parse(path).getroot()
    assert root.tag == "launch" and not root.attrib, path
    ctx, arguments, nodes = Context({}, shares), {}, []
    for element in root:
        if element.tag == "arg":
            at = attributes(element, {"name", "default", "description"}, {"name"})
            choices = [attributes(c, {"value"}, {"value"})["value"] for c in element]
            assert all(c.tag == "choice" for c in element), f"<arg {at['name']}>"
            default = None if "default" not in at else xml_text(at["default"], ctx)
            declare(arguments, ctx, at["name"], Argument(
                default, at.get("description"), tuple(choices) if choices else None), given)
        else:
            assert element.tag == "node", f"{path.name}: <{element.tag}> is unknown to this test"
            nodes.append(xml_node(element, ctx))
    assert not set(given) - set(arguments), f"{path.name} does not declare {set(given)}"
    return Launch(arguments, tuple(nodes))


def read_launch(path: Path, given: dict[str, str] | None = None,
                shares: dict[str, Path] | None = None) -> Launch:
    """The launch file at ``path`` (.launch.py or .launch.xml) resolved with the ``given``
    argument values over the defaults; ``shares`` maps packages to their share directories
    (default: this package's is this tree, whose config/ and launch/ colcon installs there)."""
    reader = read_python if path.name.endswith(".launch.py") else read_xml
    return reader(path, given or {}, shares or {PACKAGE: REPO})


# ----- the package the launch files must match


def installed_executables() -> dict[str, str]:
    """setup.py's console scripts (name -> entry point), read without running it: colcon
    installs every one of them to lib/promp_predictor, where launch finds the executables."""
    found = {}
    for node in ast.walk(ast.parse((REPO / "setup.py").read_text())):
        if isinstance(node, ast.Assign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "console_scripts" for t in targets):
                for script in ast.literal_eval(node.value):
                    name, _, entry = (part.strip() for part in script.partition("="))
                    found[name] = entry
    return found


def check_node(node: NodeSpec, where: str) -> None:
    """One node against the package: executable, name, parameter files and names, remaps."""
    where = f"{where}: node {node.fqn}"
    assert node.package == PACKAGE, where
    assert node.executable in installed_executables(), f"{where}: no executable {node.executable}"
    validate_node_name(node.name)
    validate_namespace(node.namespace)
    assert node.name == NODE_NAME, where
    for path in node.param_files:
        assert path.parent == REPO / "config" and path.suffix == ".yaml", f"{where}: {path}"
        load_params(path)  # a valid parameter file of the node
    for name, value in node.params:
        if name in PARAMS:
            assert PARAMS[name].check(value) is None, f"{where}: {PARAMS[name].check(value)}"
        else:
            assert name in BOOL_PARAMS, f"{where}: no parameter {name}"
            assert not BOOL_PARAMS[name] or node.executable in BOOL_PARAMS[name], where
            assert isinstance(value, bool), f"{where}: {name}={value!r}"
    assert [src for src, _ in node.remaps] in ([POSE_TOPIC], ["pose"]), f"{where}: {node.remaps}"
    for _, dst in node.remaps:
        validate_full_topic_name(expand_topic_name(dst, node.name, node.namespace))


def launch_files(suffix: str = "") -> list[Path]:
    return sorted(LAUNCH_DIR.glob(f"*.launch{suffix}"))


def stem(path: Path) -> str:
    return path.name.split(".launch.")[0]


PAIRS = sorted({stem(p) for p in launch_files(".*")})


def probe(name: str, argument: Argument) -> str:
    """A value for an argument unlike its default: another choice, else a name of its own."""
    if argument.choices:
        return next(c for c in argument.choices if c != argument.default)
    return f"/probe/{name}"


def values(node: NodeSpec) -> set[str]:
    """Every value a node got, as text."""
    got = {node.namespace, *map(str, node.param_files), *(dst for _, dst in node.remaps)}
    return got | {str(v).lower() if isinstance(v, bool) else str(v) for _, v in node.params}


@contextlib.contextmanager
def failing(match: str) -> Iterator[None]:
    with pytest.raises(AssertionError, match=match):
        yield


# ----- the tests


def test_every_launch_file_has_both_variants_and_is_installed() -> None:
    """node, two_wrists and lifecycle, each as launch XML and Python; setup.py installs
    launch/*.launch.* (test_colcon.py checks the install)."""
    assert {"node", "two_wrists", "lifecycle"} <= set(PAIRS)
    for name in PAIRS:
        assert (LAUNCH_DIR / f"{name}.launch.py").is_file(), name
        assert (LAUNCH_DIR / f"{name}.launch.xml").is_file(), name
    assert {p.name for p in LAUNCH_DIR.iterdir()} == {p.name for p in launch_files(".*")}
    assert 'glob("launch/*.launch.*")' in (REPO / "setup.py").read_text()


@pytest.mark.parametrize("path", launch_files(".*"), ids=lambda p: p.name)
def test_every_node_is_the_package_s(path: Path) -> None:
    launch = read_launch(path)
    assert launch.nodes, path.name
    for node in launch.nodes:
        check_node(node, path.name)
        assert node.param_files, f"{path.name}: {node.fqn} has no parameter file"


@pytest.mark.parametrize("path", launch_files(".*"), ids=lambda p: p.name)
def test_every_argument_reaches_the_nodes_its_name_says(path: Path) -> None:
    """Each argument, given a value of its own, changes what the nodes get (none is dead), and
    a ``left_``/``right_`` one only the node in that namespace."""
    default = read_launch(path)
    for name, argument in default.arguments.items():
        value = probe(name, argument)
        changed = [new for old, new in zip(default.nodes, read_launch(path, {name: value}).nodes)
                   if old != new]
        assert changed, f"{path.name}: argument {name} changes nothing"
        assert all(value in values(node) for node in changed), (name, changed)
        side = name.split("_")[0]
        if side in ("left", "right"):
            assert [n.namespace for n in changed] == [f"/{side}"], (name, changed)


@pytest.mark.parametrize("suffix", [".py", ".xml"])
def test_two_wrists_are_two_nodes_with_their_own_topics_and_models(suffix: str) -> None:
    launch = read_launch(LAUNCH_DIR / f"two_wrists.launch{suffix}")
    assert {"left_pose_topic", "right_pose_topic", "left_model", "right_model",
            "params_file"} <= set(launch.arguments)
    left, right = launch.nodes
    assert (left.namespace, right.namespace) == ("/left", "/right")
    assert left.fqn != right.fqn and left.remaps != right.remaps
    models = {"left_model": "/m/l.npz", "right_model": "/m/r.npz"}
    left, right = read_launch(LAUNCH_DIR / f"two_wrists.launch{suffix}", models).nodes
    assert (dict(left.params)["model_path"], dict(right.params)["model_path"]) == (
        "/m/l.npz", "/m/r.npz")
    assert left.param_files == right.param_files == (REPO / "config" / "params.yaml",)


@pytest.mark.parametrize("suffix", [".py", ".xml"])
def test_node_launch_defaults(suffix: str) -> None:
    launch = read_launch(LAUNCH_DIR / f"node.launch{suffix}")
    defaults = {name: a.default for name, a in launch.arguments.items()}
    assert defaults == {"params_file": str(REPO / "config" / "params.yaml"),
                        "pose_topic": "/vrpn_mocap/wrist/pose", "model_path": "",
                        "namespace": "", "use_sim_time": "false"}
    (node,) = launch.nodes
    assert (node.fqn, node.executable, node.remaps) == (
        "/promp_predictor", "node", ((POSE_TOPIC, "/vrpn_mocap/wrist/pose"),))
    assert dict(node.params) == {"model_path": "", "use_sim_time": False}


def test_the_lifecycle_node_is_a_lifecycle_node_that_starts_itself() -> None:
    for suffix in (".py", ".xml"):
        launch = read_launch(LAUNCH_DIR / f"lifecycle.launch{suffix}")
        assert launch.arguments["autostart"].default == "true"
        (node,) = launch.nodes
        assert node.executable == LIFECYCLE_EXECUTABLE and dict(node.params)["autostart"] is True
        off = read_launch(LAUNCH_DIR / f"lifecycle.launch{suffix}", {"autostart": "false"})
        assert dict(off.nodes[0].params)["autostart"] is False
    # Jazzy's launch XML has no lifecycle_node tag: only the Python file follows its states
    assert read_launch(LAUNCH_DIR / "lifecycle.launch.py").nodes[0].action == "lifecycle_node"
    for name in PAIRS:
        for node in read_launch(LAUNCH_DIR / f"{name}.launch.py").nodes:
            assert (node.action == "lifecycle_node") == (node.executable == LIFECYCLE_EXECUTABLE)


@pytest.mark.parametrize("name", PAIRS)
def test_xml_and_python_variants_are_the_same_launch(name: str) -> None:
    """The same arguments (defaults, descriptions, choices) and nodes, at the defaults and with
    every argument given; the lifecycle node is a LifecycleNode only in Python."""
    python, xml = LAUNCH_DIR / f"{name}.launch.py", LAUNCH_DIR / f"{name}.launch.xml"
    arguments = read_launch(python).arguments
    for given in ({}, {n: probe(n, a) for n, a in arguments.items()}):
        a, b = read_launch(python, given), read_launch(xml, given)
        assert a.arguments == b.arguments
        assert [replace(n, action="node") for n in a.nodes] == list(b.nodes)


@pytest.mark.parametrize("path", launch_files(".*"), ids=lambda p: p.name)
def test_every_executable_s_entry_point_exists(path: Path) -> None:
    """The function each executable runs is defined in its module (read, not imported)."""
    for node in read_launch(path).nodes:
        module, _, function = installed_executables()[node.executable].partition(":")
        source = REPO / Path(*module.split(".")).with_suffix(".py")
        assert source.is_file(), f"{node.executable}: no module {module}"
        defined = {n.name for n in ast.parse(source.read_text()).body
                   if isinstance(n, ast.FunctionDef)}
        assert function in defined, f"{node.executable}: {module} defines no {function}()"


@pytest.mark.parametrize("path", launch_files(".*"), ids=lambda p: p.name)
def test_the_parameter_file_reaches_every_node(path: Path) -> None:
    """ROS gives a node a parameter file's entry only when the entry's key matches the node's
    full name (``promp_predictor`` is ``/promp_predictor``; ``/**/promp_predictor`` matches it
    in any namespace): every node of the file, in its namespace (and in another one where the
    file takes a ``namespace``), has an entry in its parameter file."""
    runs = [{}] + ([{"namespace": "/probe"}] if "namespace" in read_launch(path).arguments
                   else [])
    for given in runs:
        for node in read_launch(path, given).nodes:
            for params in node.param_files:
                try:
                    load_params(params, node_name=node.fqn.lstrip("/"))
                except ValueError as exc:
                    pytest.fail(f"{path.name}: {exc} (a key /**/{NODE_NAME} matches the node "
                                "in any namespace)", pytrace=False)


# ----- the checks catch what they are for


def test_the_checks_refuse_a_wrong_node(tmp_path: Path) -> None:
    good = read_launch(LAUNCH_DIR / "node.launch.xml").nodes[0]
    check_node(good, "good")
    for bad, match in [(replace(good, executable="talker"), "no executable talker"),
                       (replace(good, package="demo_nodes_py"), "node /promp_predictor"),
                       (replace(good, params=(("treshold", 0.5),)), "no parameter treshold"),
                       (replace(good, params=(("threshold", 2.0),)), r"threshold must be in"),
                       (replace(good, params=(("autostart", True),)), "node /promp_predictor"),
                       (replace(good, remaps=(("~/pos", "/a"),)), "~/pos"),
                       (replace(good, param_files=(tmp_path / "p.yaml",)), "p.yaml")]:
        with failing(match):
            check_node(bad, "bad")


def test_the_readers_refuse_what_launch_would(tmp_path: Path) -> None:
    xml = (LAUNCH_DIR / "node.launch.xml").read_text()
    cases = [("$(var pose_topic)", "$(var pose_topc)", "pose_topc"),
             ('output="screen"', 'outptu="screen"', "outptu"),
             ('type="bool"', 'type="boolean"', "boolean"),
             ("<remap ", "<remapp ", "remapp")]
    for old, new, match in cases:
        path = tmp_path / f"{len(list(tmp_path.iterdir()))}.launch.xml"
        path.write_text(xml.replace(old, new, 1))
        with failing(match):
            read_launch(path)
    with failing("use_sim_time:=yes"):
        read_launch(LAUNCH_DIR / "node.launch.xml", {"use_sim_time": "yes"})
    with failing("does not declare"):
        read_launch(LAUNCH_DIR / "node.launch.py", {"left_model": "/m.npz"})
    source = (LAUNCH_DIR / "node.launch.py").read_text()
    path = tmp_path / "bad.launch.py"
    path.write_text(source.replace('output="screen"', 'output="screen", respwan=True'))
    with failing("respwan"):
        read_launch(path)


def test_a_parameter_file_reaches_namespaced_nodes_only_with_a_wildcard(tmp_path: Path) -> None:
    """What ``test_the_parameter_file_reaches_every_node`` relies on, in ROS's terms."""
    plain, wild = tmp_path / "plain.yaml", tmp_path / "wild.yaml"
    for path, key in ((plain, NODE_NAME), (wild, f"/**/{NODE_NAME}")):
        path.write_text(yaml.safe_dump({key: {"ros__parameters": {"threshold": 0.5}}}))
    for node_name in (NODE_NAME, f"left/{NODE_NAME}"):
        assert load_params(wild, node_name=node_name)["threshold"] == 0.5
    assert load_params(plain)["threshold"] == 0.5
    with pytest.raises(ValueError, match="no entry for node"):
        load_params(plain, node_name=f"left/{NODE_NAME}")

"""PEP 517 build backend of the natmo Python package, standard library only.

Why not setuptools: pip builds in an isolated environment and installs the backend's
requirements from an index first, which fails on a machine without network; Debian ships no
`wheel` wheel to satisfy setuptools' bdist_wheel offline. A pure-Python package needs only a
zip with the right metadata, so the backend writes it. The one real build step is the gRPC
stubs: generated here from natmo's .proto files with Debian's protoc and grpc_python_plugin,
never checked in.
"""
import base64
import hashlib
import io
import os
import shutil
import subprocess
import tarfile
import tempfile
import tomllib
import zipfile

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # client/python


def _project():
    with open(os.path.join(HERE, "pyproject.toml"), "rb") as f:
        return tomllib.load(f)["project"]


def _proto_dir():
    for candidate in (os.environ.get("NATMO_PROTO_DIR"), os.path.join(HERE, "proto"),
                      os.path.join(HERE, "..", "..", "proto")):
        if candidate and os.path.isfile(os.path.join(candidate, "natmo", "v1", "naturalness.proto")):
            return os.path.abspath(candidate)
    raise RuntimeError("natmo_build: natmo/v1/naturalness.proto not found (looked in $NATMO_PROTO_DIR, "
                       f"{HERE}/proto and {HERE}/../../proto)")


def _generate_stubs(out_dir):
    """natmo/v1/naturalness_pb2{,_grpc}.py into out_dir (a package root)."""
    protoc, plugin = shutil.which("protoc"), shutil.which("grpc_python_plugin")
    if not protoc or not plugin:
        raise RuntimeError("natmo_build: protoc and grpc_python_plugin are needed to generate the gRPC stubs "
                           "(Debian: apt install protobuf-compiler protobuf-compiler-grpc)")
    proto = _proto_dir()
    subprocess.run([protoc, f"-I{proto}", f"--python_out={out_dir}", f"--grpc_out={out_dir}",
                    f"--plugin=protoc-gen-grpc={plugin}", os.path.join(proto, "natmo", "v1", "naturalness.proto")],
                   check=True)
    open(os.path.join(out_dir, "natmo", "v1", "__init__.py"), "w").close()


def _metadata(project):
    lines = ["Metadata-Version: 2.1", f"Name: {project['name']}", f"Version: {project['version']}",
             f"Summary: {project['description']}", f"Requires-Python: {project['requires-python']}"]
    lines += [f"Requires-Dist: {d}" for d in project.get("dependencies", [])]
    return "\n".join(lines) + "\n"


def _record_line(name, data):
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def get_requires_for_build_wheel(config_settings=None):
    return []


def get_requires_for_build_sdist(config_settings=None):
    return []


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    project = _project()
    name, version = project["name"], project["version"]
    files = {}  # archive name -> bytes
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(os.path.join(HERE, "natmo"), os.path.join(tmp, "natmo"),
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "v1"))
        _generate_stubs(tmp)
        for root, _, names in os.walk(os.path.join(tmp, "natmo")):
            for n in sorted(names):
                path = os.path.join(root, n)
                with open(path, "rb") as f:
                    files[os.path.relpath(path, tmp).replace(os.sep, "/")] = f.read()
    info = f"{name}-{version}.dist-info"
    files[f"{info}/METADATA"] = _metadata(project).encode()
    files[f"{info}/WHEEL"] = b"Wheel-Version: 1.0\nGenerator: natmo_build\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    scripts = project.get("scripts", {})
    if scripts:
        files[f"{info}/entry_points.txt"] = ("[console_scripts]\n" + "".join(
            f"{k} = {v}\n" for k, v in scripts.items())).encode()
    record = [_record_line(n, d) for n, d in sorted(files.items())] + [f"{info}/RECORD,,"]
    files[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode()
    wheel_name = f"{name}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(os.path.join(wheel_directory, wheel_name), "w", zipfile.ZIP_DEFLATED) as z:
        for n, d in sorted(files.items()):
            z.writestr(zipfile.ZipInfo(n, date_time=(1980, 1, 1, 0, 0, 0)), d)  # reproducible
    return wheel_name


def build_sdist(sdist_directory, config_settings=None):
    """The package sources and the .proto files they are built from, so the sdist builds alone."""
    project = _project()
    base = f"{project['name']}-{project['version']}"
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for rel in ("pyproject.toml", "build_backend/natmo_build.py"):
            tar.add(os.path.join(HERE, rel), f"{base}/{rel}")
        tar.add(os.path.join(HERE, "natmo"), f"{base}/natmo",
                filter=lambda t: None if "__pycache__" in t.name or t.name.endswith("/v1") else t)
        tar.add(os.path.join(_proto_dir(), "natmo", "v1", "naturalness.proto"), f"{base}/proto/natmo/v1/naturalness.proto")
    out = f"{base}.tar.gz"
    with open(os.path.join(sdist_directory, out), "wb") as f:
        f.write(buf.getvalue())
    return out

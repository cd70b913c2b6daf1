"""Builds the gRPC stubs from the repository's proto/ with grpcio-tools at install time, so
the client can never drift from the daemon's contract."""

import pathlib

from setuptools import setup

HERE = pathlib.Path(__file__).resolve().parent
PROTO_ROOT = HERE.parent.parent / "proto"


def generate(into: pathlib.Path) -> None:
    from grpc_tools import protoc  # a build requirement (pyproject.toml)
    import grpc_tools

    proto = PROTO_ROOT / "swp" / "v1" / "swp.proto"
    if not proto.exists():
        raise SystemExit(f"swp-client: {proto} not found; install from a checkout of the swp repository")
    include = pathlib.Path(grpc_tools.__file__).parent / "_proto"
    (into / "swp" / "v1").mkdir(parents=True, exist_ok=True)
    args = ["protoc", f"-I{PROTO_ROOT}", f"-I{include}", f"--python_out={into}", f"--grpc_python_out={into}", str(proto)]
    if protoc.main(args) != 0:
        raise SystemExit("swp-client: protoc failed on " + str(proto))
    for pkg in (into / "swp", into / "swp" / "v1"):
        (pkg / "__init__.py").touch()
    # grpc_tools writes absolute imports (`from swp.v1 import swp_pb2`); make them package-relative.
    grpc_file = into / "swp" / "v1" / "swp_pb2_grpc.py"
    grpc_file.write_text(grpc_file.read_text().replace("from swp.v1 import swp_pb2", "from . import swp_pb2"))


# Every setuptools step (metadata, wheel, editable) needs the stub packages to exist.
generate(HERE / "swp_client")
setup()

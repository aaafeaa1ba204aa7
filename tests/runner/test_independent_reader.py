"""The log read by an independent MCAP implementation: @mcap/core, the MCAP project's
TypeScript library, under Node.js (installed from the npm registry into a temporary
folder), through the summary and chunk indexes with every chunk's CRC checked.  It must
see exactly what the Python ``mcap`` reader sees."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

SCRIPT = Path(__file__).parent / "data" / "read_mcap.mjs"
PACKAGES = ["@mcap/core@2.2.2", "fzstd@0.1.1"]


@pytest.fixture(scope="module")
def node_reader(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("Node.js and npm are not installed")
    folder = tmp_path_factory.mktemp("node-reader")
    install = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent",
                              *PACKAGES], cwd=folder, capture_output=True, text=True,
                             timeout=300)
    assert install.returncode == 0, install.stderr
    shutil.copy(SCRIPT, folder / SCRIPT.name)
    return folder / SCRIPT.name


def python_view(path: Path) -> dict:
    """What the script prints, computed with the Python reader."""
    topics: dict[str, dict] = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        hashes = {}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            topics[channel.topic] = {
                "count": 0, "first": None, "last": None, "encoding": channel.message_encoding,
                "metadata": dict(channel.metadata), "schema": schema.name,
                "schemaEncoding": schema.encoding,
                "schemaSha": hashlib.sha256(schema.data).hexdigest()}
            hashes[channel.topic] = hashlib.sha256()
        for _, channel, message in reader.iter_messages(log_time_order=True):
            topic = topics[channel.topic]
            topic["count"] += 1
            topic["first"] = topic["first"] or str(message.log_time)
            topic["last"] = str(message.log_time)
            digest = hashes[channel.topic]
            digest.update(f"{message.log_time} {message.publish_time} "
                          f"{len(message.data)}\n".encode())
            digest.update(message.data)
        for name, digest in hashes.items():
            topics[name]["hash"] = digest.hexdigest()
        profile = reader.get_header().profile
    return {"profile": profile, "topics": topics,
            "messages": summary.statistics.message_count}


def test_the_typescript_reader_reads_the_same_log(node_reader: Path, short_run) -> None:
    result = subprocess.run(["node", str(node_reader), str(short_run.log)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    seen = json.loads(result.stdout)
    expected = python_view(short_run.log)
    assert seen == expected
    assert {"/run/config", "/plant/lorenz", "/crm/state", "/mpc", "/model", "/events",
            "/metrics", "/run/phase"} <= set(seen["topics"])
    assert seen["topics"]["/plant/lorenz"]["count"] > 3000

"""A sweep submitted to a two-node cluster on 127.0.0.1 writes its results to S3 (moto on
loopback): issue 13's end-to-end check. Slow (two Ray nodes, six trials): `make test-slow`."""

import sys
import uuid

import pyarrow.dataset as pads
import pyarrow.fs as pafs
import pytest
from moto.server import ThreadedMotoServer

from tests.ray_cluster import LoopbackCluster, finish, free_port
from tests.sweep_helpers import REPO

pytestmark = pytest.mark.slow


def test_a_job_on_two_nodes_writes_its_sweep_to_s3() -> None:
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=free_port(), verbose=False)
    server.start()
    cluster = LoopbackCluster()
    try:
        host, port = server.get_host_and_port()
        endpoint = f"http://{host}:{port}"
        aws = {
            "AWS_ENDPOINT_URL": endpoint,
            "AWS_ACCESS_KEY_ID": "testing",
            "AWS_SECRET_ACCESS_KEY": "testing",
            "AWS_REGION": "us-east-1",
            "AWS_EC2_METADATA_DISABLED": "true",
        }
        bucket = f"mbtrpo-{uuid.uuid4().hex[:12]}"
        s3 = pafs.S3FileSystem(
            access_key="testing",
            secret_key="testing",
            region="us-east-1",
            endpoint_override=endpoint,
            allow_bucket_creation=True,
        )
        s3.create_dir(bucket)
        cluster.start_head()
        cluster.add_node()
        head, second = (node.node_id() for node in cluster.nodes)
        # The credentials reach the job's driver and every trial worker as environment
        # variables of the job (fake ones: moto's), never through the sweep's parameters.
        sweep = ["sweeps/smoke.yaml", "--out", f"s3://{bucket}/smoke", "--shared-storage"]
        job = cluster.submit(REPO, sys.executable, "-m", "mbtrpo", "sweep", *sweep, env_vars=aws)
        code, output = finish(job, timeout=900)
        assert code == 0, output[-3000:]
        assert "6 ok, 0 failed" in output
        runs = pads.dataset(f"{bucket}/smoke/runs", filesystem=s3, partitioning="hive").to_table()
        assert runs.num_rows == 6
        assert set(runs.column("status").to_pylist()) == {"ok"}
        assert set(runs.column("node_id").to_pylist()) == {head, second}
    finally:
        cluster.stop()
        server.stop()

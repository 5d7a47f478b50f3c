"""The cluster definitions shipped in the repo: cluster.yaml (Ray's cluster launcher) and the
KubeRay RayJob (deploy/rayjob.yaml), checked offline."""

import copy
import re
import shlex
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import ray
import yaml
from ray.autoscaler._private.util import prepare_config, validate_config

from mbtrpo.cli import _parser
from mbtrpo.sweep.files import load_sweep
from tests.sweep_helpers import REPO

IMAGE_ROOT = "/home/ray/mbtrpo"  # where deploy/Dockerfile puts the project


def _cluster_yaml() -> dict[str, Any]:
    config: dict[str, Any] = yaml.safe_load((REPO / "cluster.yaml").read_text())
    return config


def test_cluster_yaml_passes_the_cluster_launchers_checks() -> None:
    # What `ray up` does before it starts anything: fill in the provider's defaults, then
    # validate against the launcher's JSON schema (ray/autoscaler/ray-schema.json).
    config = _cluster_yaml()
    validate_config(prepare_config(copy.deepcopy(config)))
    assert config["auth_mode"] == "token"  # ray up ships the token and sets RAY_AUTH_MODE
    head = " ".join(config["head_start_ray_commands"])
    assert "--dashboard-host=127.0.0.1" in head  # the job API on the head's loopback only


@pytest.mark.parametrize(
    "damage",
    [
        lambda config: config.update(head_start_ray_comands=[]),  # a misspelt key
        lambda config: config.update(auth_mode="tokens"),
        lambda config: config.update(max_workers=-1),
    ],
)
def test_the_launchers_checks_refuse_a_damaged_cluster_yaml(damage: Any) -> None:
    config = _cluster_yaml()
    damage(config)
    with pytest.raises(jsonschema.ValidationError):
        validate_config(prepare_config(config))


def _rayjob() -> dict[str, Any]:
    manifest: dict[str, Any] = yaml.safe_load((REPO / "deploy" / "rayjob.yaml").read_text())
    return manifest


def test_the_rayjob_runs_a_sweep_of_the_repo_with_results_on_object_storage() -> None:
    job = _rayjob()
    assert job["apiVersion"] == "ray.io/v1" and job["kind"] == "RayJob"
    argv = shlex.split(job["spec"]["entrypoint"])
    assert argv[:4] == ["python", "-m", "mbtrpo", "sweep"]
    args = _parser().parse_args(argv[3:])  # the command line mbtrpo accepts
    assert args.file.startswith(f"{IMAGE_ROOT}/")
    sweep = load_sweep(REPO / Path(args.file).relative_to(IMAGE_ROOT))  # a shipped sweep file
    assert sweep.configs
    assert args.out.startswith("s3://")  # every node reaches it; no --shared-storage needed
    assert not args.shared_storage


def test_the_rayjob_cluster_matches_the_image_and_is_authenticated() -> None:
    spec = _rayjob()["spec"]["rayClusterSpec"]
    assert spec["rayVersion"] == ray.__version__
    dockerfile = (REPO / "deploy" / "Dockerfile").read_text()
    base = re.search(r"^FROM rayproject/ray:(\S+)-py311-cpu$", dockerfile, re.MULTILINE)
    assert base is not None and base.group(1) == ray.__version__
    assert spec["authOptions"] == {"mode": "token"}
    # The dashboard's job API stays inside the cluster: the head Service is KubeRay's default
    # ClusterIP (its submitter pod needs port 8265 there), never a LoadBalancer or NodePort.
    assert spec["headGroupSpec"].get("serviceType", "ClusterIP") == "ClusterIP"
    groups = [spec["headGroupSpec"], *spec["workerGroupSpecs"]]
    for group in groups:
        for container in group["template"]["spec"]["containers"]:
            # Credentials from a Kubernetes secret, as environment variables, on every pod.
            assert {"secretRef": {"name": "mbtrpo-s3"}} in container["envFrom"]
            assert container["image"] == groups[0]["template"]["spec"]["containers"][0]["image"]

"""The object-storage filesystems of a store: S3 and GCS through pyarrow, credentials and
endpoints from the environment (``AWS_*`` variables or ``~/.aws``; Google's default credentials
or ``STORAGE_EMULATOR_HOST``), never from mbtrpo's own files; with short timeouts and a few
retries so that an unreachable endpoint is an error, not a hang.
"""

from __future__ import annotations

import configparser
import datetime as dt
import os
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

import pyarrow as pa
import pyarrow.fs as pafs

from mbtrpo.errors import ResultsError, error_line

CONNECT_TIMEOUT_S = 5.0
REQUEST_TIMEOUT_S = 30.0
MAX_ATTEMPTS = 3
FIRST_ANSWER_S = 5.0
"""How long the first request to an endpoint may wait for an answer, once, before any other:
an endpoint that accepts connections and never answers would otherwise cost every retry of
every request its full timeout (about 90 s before the first error)."""


def _env(*names: str) -> str | None:
    for name in names:
        value = os.environ.get(name, "").strip()
        if value:
            return value
    return None


def _aws_config_value(key: str) -> str | None:
    """``key`` of the active profile in the AWS config file (``~/.aws/config``), if any."""
    path = Path(_env("AWS_CONFIG_FILE") or Path.home() / ".aws" / "config").expanduser()
    profile = _env("AWS_PROFILE", "AWS_DEFAULT_PROFILE") or "default"
    parser = configparser.RawConfigParser()
    try:
        parser.read(path)
    except (OSError, configparser.Error):
        return None
    for section in (profile, f"profile {profile}"):
        if parser.has_option(section, key):
            return parser.get(section, key).strip() or None
    return None


def _aws_credentials_configured() -> bool:
    """Whether any source of AWS credentials but the EC2 instance profile is set up here."""
    if _env("AWS_ACCESS_KEY_ID", "AWS_PROFILE", "AWS_WEB_IDENTITY_TOKEN_FILE"):
        return True
    if _env("AWS_CONTAINER_CREDENTIALS_RELATIVE_URI", "AWS_CONTAINER_CREDENTIALS_FULL_URI"):
        return True
    files = [
        _env("AWS_SHARED_CREDENTIALS_FILE") or Path.home() / ".aws" / "credentials",
        _env("AWS_CONFIG_FILE") or Path.home() / ".aws" / "config",
    ]
    return any(Path(f).expanduser().is_file() for f in files)


def _s3(bucket: str) -> pafs.FileSystem:
    """An S3 filesystem configured from the standard AWS variables and files only."""
    metadata_off = os.environ.get("AWS_EC2_METADATA_DISABLED", "").lower() == "true"
    if not _aws_credentials_configured() and metadata_off:
        raise ResultsError(
            "no AWS credentials: set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, AWS_PROFILE, "
            "or ~/.aws/credentials"
        )
    endpoint = _env("AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL") or _aws_config_value("endpoint_url")
    region = _env("AWS_REGION", "AWS_DEFAULT_REGION") or _aws_config_value("region")
    if region is None and endpoint is not None:
        region = "us-east-1"  # a custom endpoint ignores it; never ask EC2's metadata for one
    if region is None:
        try:  # as FileSystem.from_uri does: ask S3 where the bucket lives
            region = pafs.resolve_s3_region(bucket)
        except (OSError, pa.ArrowException) as error:
            raise ResultsError(f"s3://{bucket}: cannot find its region ({error_line(error)}); "
                               "set AWS_REGION") from None  # fmt: skip

    def s3(timeout: float, attempts: int) -> pafs.FileSystem:
        return pafs.S3FileSystem(
            region=region,
            endpoint_override=endpoint,
            connect_timeout=CONNECT_TIMEOUT_S,
            request_timeout=timeout,
            retry_strategy=pafs.AwsStandardS3RetryStrategy(max_attempts=attempts),
        )

    _answers(s3(FIRST_ANSWER_S, 1), bucket, f"the S3 endpoint {endpoint or 'of AWS'}")
    return s3(REQUEST_TIMEOUT_S, MAX_ATTEMPTS)


def _answers(filesystem: pafs.FileSystem, bucket: str, endpoint: str) -> None:
    """Raise :class:`ResultsError` when ``filesystem`` (built with a short request timeout and
    one attempt) gets no answer about ``bucket`` in time (other errors are left to the request
    that meets them again: their messages name the cause, e.g. refused credentials)."""
    try:
        filesystem.get_file_info(bucket)
    except (OSError, pa.ArrowException) as error:
        if "Timeout was reached" in str(error):
            raise ResultsError(_silent(endpoint)) from None


def _http_answers(url: str, endpoint: str) -> None:
    """The same for an HTTP endpoint pyarrow gives no request timeout for (the GCS emulator):
    any HTTP answer, an error status included, is an answer."""
    try:
        with urllib.request.urlopen(url, timeout=FIRST_ANSWER_S):
            pass
    except urllib.error.HTTPError:
        pass
    except (TimeoutError, urllib.error.URLError) as error:
        if isinstance(error, TimeoutError) or isinstance(error.reason, TimeoutError):
            raise ResultsError(_silent(endpoint)) from None


def _silent(endpoint: str) -> str:
    return f"{endpoint} accepted the connection but did not answer within {FIRST_ANSWER_S:g} s"


def _gcs() -> pafs.FileSystem:
    """A GCS filesystem: Google's default credentials, or the emulator of STORAGE_EMULATOR_HOST."""
    retry = dt.timedelta(seconds=REQUEST_TIMEOUT_S)
    emulator = _env("STORAGE_EMULATOR_HOST")
    if emulator is None:
        return pafs.GcsFileSystem(retry_time_limit=retry)
    parts = urlsplit(emulator if "://" in emulator else f"http://{emulator}")
    if parts.scheme not in ("http", "https") or not parts.netloc or parts.path.strip("/"):
        raise ResultsError(
            f"STORAGE_EMULATOR_HOST={emulator}: not an emulator's address (http://HOST:PORT)"
        )

    def gcs(limit: dt.timedelta) -> pafs.FileSystem:
        return pafs.GcsFileSystem(
            anonymous=True,
            endpoint_override=parts.netloc,
            scheme=parts.scheme,
            retry_time_limit=limit,
        )

    _http_answers(f"{parts.scheme}://{parts.netloc}/storage/v1/b", f"the GCS emulator {emulator}")
    return gcs(retry)


def _filesystem(scheme: str, bucket: str) -> pafs.FileSystem:
    """A filesystem for ``bucket``, configured from the environment as it is now."""
    if scheme == "s3":
        return _s3(bucket)
    return _gcs()

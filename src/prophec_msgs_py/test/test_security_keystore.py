"""The SROS2 keystore: sros2's layout and file names, certificates and S/MIME signatures that openssl
accepts, permissions that give each prophec node only its own topics, and the CLI's handling of bad input."""

from __future__ import annotations

import io
import os
import shutil
import stat
import subprocess
import sys
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path

import pytest
from cryptography import x509

from prophec_msgs_py import topics
from prophec_msgs_py.security import cli, keystore, policy, smime
from prophec_msgs_py.security.errors import KeystoreError
from prophec_msgs_py.security.permissions import parse_permissions

DOMAIN = 7
OPENSSL = shutil.which("openssl")
needs_openssl = pytest.mark.skipif(OPENSSL is None, reason="openssl is not installed")
ENCLAVES = {"sim": "/prophec/sim", "planner": "/prophec/planner", "executor": "/prophec/executor",
            "client": "/prophec/client", "dsg_bridge": "/prophec/dsg_bridge"}


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> keystore.Keystore:
    root = tmp_path_factory.mktemp("security") / "keystore"
    made = keystore.create_keystore(root, DOMAIN)
    for role_name, enclave in ENCLAVES.items():
        keystore.create_enclave(root, enclave, DOMAIN)
        keystore.create_permissions(root, enclave, role_name, domain_id=DOMAIN)
    keystore.create_enclave(root, "/prophec/wildcard", DOMAIN)
    return made


def _openssl(*args: str) -> subprocess.CompletedProcess[str]:
    assert OPENSSL is not None
    return subprocess.run([OPENSSL, *args], capture_output=True, text=True, timeout=60, check=False)


def test_keystore_has_sros2_layout_and_file_names(store: keystore.Keystore) -> None:
    root = store.root
    for name in ("public/ca.cert.pem", "public/identity_ca.cert.pem", "public/permissions_ca.cert.pem",
                 "private/ca.key.pem", "private/identity_ca.key.pem", "private/permissions_ca.key.pem",
                 "enclaves/governance.xml", "enclaves/governance.p7s"):
        assert (root / name).is_file(), name
    for link in ("public/identity_ca.cert.pem", "public/permissions_ca.cert.pem"):
        assert os.readlink(root / link) == "ca.cert.pem"
    for enclave in (*ENCLAVES.values(), "/prophec/wildcard"):
        folder = root / "enclaves" / enclave.lstrip("/")
        assert sorted(p.name for p in folder.iterdir()) == sorted(
            ["cert.pem", "key.pem", "identity_ca.cert.pem", "permissions_ca.cert.pem", "governance.p7s",
             "permissions.xml", "permissions.p7s"])
        assert os.readlink(folder / "governance.p7s") == "../../governance.p7s"
        assert os.readlink(folder / "identity_ca.cert.pem") == "../../../public/identity_ca.cert.pem"
        assert stat.S_IMODE((folder / "key.pem").stat().st_mode) == keystore.PRIVATE_KEY_MODE
    assert stat.S_IMODE((root / "private/ca.key.pem").stat().st_mode) == keystore.PRIVATE_KEY_MODE
    assert store.is_valid()
    assert store.enclave_names() == sorted([*ENCLAVES.values(), "/prophec/wildcard"])


def test_certificates_are_ecdsa_p256_and_name_their_enclave(store: keystore.Keystore) -> None:
    ca = store.identity_ca()
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    cert = store.load_cert(store.enclave_dir("/prophec/planner") / "cert.pem")
    assert cert.subject.rfc4514_string() == "CN=/prophec/planner"
    assert cert.issuer == ca.subject
    cert.verify_directly_issued_by(ca)
    assert cert.public_key().curve.name == "secp256r1"  # type: ignore[union-attr]
    assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca


@needs_openssl
def test_openssl_verifies_certificate_chain(store: keystore.Keystore) -> None:
    for enclave in ENCLAVES.values():
        result = _openssl("verify", "-CAfile", str(store.public / "identity_ca.cert.pem"),
                          str(store.enclave_dir(enclave) / "cert.pem"))
        assert result.returncode == 0 and ": OK" in result.stdout, result.stderr


@needs_openssl
def test_openssl_smime_verifies_governance_and_permissions(store: keystore.Keystore) -> None:
    signed = [store.enclaves / "governance.p7s"] + [store.enclave_dir(e) / "permissions.p7s" for e in ENCLAVES.values()]
    for path in signed:
        result = _openssl("smime", "-verify", "-in", str(path), "-CAfile", str(store.public / "permissions_ca.cert.pem"),
                          "-out", os.devnull)
        assert result.returncode == 0, f"{path}: {result.stderr}"
        assert "Verification successful" in result.stderr


@needs_openssl
def test_openssl_rejects_tampered_permissions(store: keystore.Keystore, tmp_path: Path) -> None:
    tampered = tmp_path / "permissions.p7s"
    original = (store.enclave_dir("/prophec/client") / "permissions.p7s").read_bytes()
    tampered.write_bytes(original.replace(b"rt/prophec/search_request", b"rt/prophec/leaf_goal_xxxxx"))
    result = _openssl("smime", "-verify", "-in", str(tampered), "-CAfile", str(store.public / "permissions_ca.cert.pem"),
                      "-out", os.devnull)
    assert result.returncode != 0


def test_python_verifier_agrees_with_openssl_cases(store: keystore.Keystore, tmp_path: Path) -> None:
    ca = store.permissions_ca()
    signed = (store.enclave_dir("/prophec/client") / "permissions.p7s").read_bytes()
    document = smime.verify(signed, ca, "permissions.p7s")
    assert document.replace(b"\r\n", b"\n") == (store.enclave_dir("/prophec/client") / "permissions.xml").read_bytes()
    with pytest.raises(KeystoreError, match="digest mismatch"):
        smime.verify(signed.replace(b"rt/prophec/search_request", b"rt/prophec/leaf_goal_xxxxx"), ca)
    other = keystore.create_keystore(tmp_path / "other", DOMAIN)
    with pytest.raises(KeystoreError, match="another certificate"):
        smime.verify(signed, other.permissions_ca())
    with pytest.raises(KeystoreError, match="not an S/MIME"):
        smime.verify(b"<dds/>", ca)


def test_governance_signs_and_encrypts(store: keystore.Keystore) -> None:
    root = ET.fromstring(smime.verify((store.enclaves / "governance.p7s").read_bytes(), store.permissions_ca()))
    rule = root.find("domain_access_rules/domain_rule")
    assert rule is not None
    assert rule.findtext("domains/id") == str(DOMAIN)
    assert rule.findtext("allow_unauthenticated_participants") == "false"
    assert rule.findtext("enable_join_access_control") == "true"
    assert rule.findtext("rtps_protection_kind") == "SIGN"
    assert rule.findtext("discovery_protection_kind") == "ENCRYPT"
    topic_rule = rule.find("topic_access_rules/topic_rule")
    assert topic_rule is not None
    assert topic_rule.findtext("topic_expression") == "*"
    assert topic_rule.findtext("data_protection_kind") == "ENCRYPT"
    assert topic_rule.findtext("enable_write_access_control") == "true"
    assert topic_rule.findtext("enable_read_access_control") == "true"


def _check_schema_structure(document: bytes) -> None:
    """The structure DDS Security's permissions.xsd requires (no empty <topics/>, order of a grant's parts)."""
    root = ET.fromstring(document)
    assert root.tag == "dds" and [c.tag for c in root] == ["permissions"]
    grants = list(root.find("permissions"))  # type: ignore[arg-type]
    assert grants and all(g.tag == "grant" and g.get("name") for g in grants)
    for grant in grants:
        tags = [c.tag for c in grant]
        assert tags[0] == "subject_name" and tags[1] == "validity" and tags[-1] == "default"
        assert set(tags[2:-1]) <= {"allow_rule", "deny_rule"} and tags[2:-1]
        for when in ("validity/not_before", "validity/not_after"):
            datetime.fromisoformat(grant.findtext(when) or "")
        assert grant.findtext("default") in ("ALLOW", "DENY")
        for rule in grant.findall("allow_rule") + grant.findall("deny_rule"):
            parts = [c.tag for c in rule]
            assert parts[0] == "domains" and all(int(i.text or "") >= 0 for i in rule.find("domains"))  # type: ignore[union-attr]
            assert parts[1:] == sorted(parts[1:], key=["publish", "subscribe", "relay"].index)
            for criteria in list(rule)[1:]:
                topic_list = criteria.find("topics")
                assert topic_list is not None and len(topic_list) > 0 and all(t.tag == "topic" and t.text for t in topic_list)


def test_permissions_follow_the_schema_structure(store: keystore.Keystore) -> None:
    for enclave in (*ENCLAVES.values(), "/prophec/wildcard"):
        _check_schema_structure((store.enclave_dir(enclave) / "permissions.xml").read_bytes())


def test_permissions_validate_against_sros2_schema_when_given(store: keystore.Keystore) -> None:
    """Set PROPHEC_SROS2_SCHEMAS to a folder holding sros2's permissions.xsd (and governance.xsd)."""
    folder = os.environ.get("PROPHEC_SROS2_SCHEMAS")
    if not folder:
        pytest.skip("PROPHEC_SROS2_SCHEMAS is not set")
    etree = pytest.importorskip("lxml.etree")
    permissions = etree.XMLSchema(etree.parse(str(Path(folder) / "permissions.xsd")))
    for enclave in (*ENCLAVES.values(), "/prophec/wildcard"):
        permissions.assertValid(etree.parse(str(store.enclave_dir(enclave) / "permissions.xml")))
    governance_xsd = Path(folder) / "governance.xsd"
    if governance_xsd.is_file():
        etree.XMLSchema(etree.parse(str(governance_xsd))).assertValid(etree.parse(str(store.enclaves / "governance.xml")))


def _grant(store: keystore.Keystore, enclave: str):  # type: ignore[no-untyped-def]
    (grant,) = parse_permissions(smime.verify((store.enclave_dir(enclave) / "permissions.p7s").read_bytes(),
                                              store.permissions_ca()))
    return grant


def _prophec_publishers(store: keystore.Keystore, topic: topics.TopicSpec) -> set[str]:
    name = "rt" + topic.resolved()
    return {role for role, enclave in ENCLAVES.items() if _grant(store, enclave).may_publish(name, DOMAIN)}


def test_each_prophec_topic_has_only_its_own_publishers(store: keystore.Keystore) -> None:
    sims = {"sim", "dsg_bridge"}
    assert _prophec_publishers(store, topics.MAP) == sims
    assert _prophec_publishers(store, topics.floor_map_topic("floor_1")) == sims
    assert _prophec_publishers(store, topics.MAP_INFO) == sims
    assert _prophec_publishers(store, topics.SCENE_GRAPH) == sims
    assert _prophec_publishers(store, topics.OBSERVATION) == sims
    assert _prophec_publishers(store, topics.LEAF_GOAL) == {"planner"}
    assert _prophec_publishers(store, topics.EPISODE_STATUS) == {"planner"}
    assert _prophec_publishers(store, topics.ARRIVAL) == {"executor"}
    assert _prophec_publishers(store, topics.GOAL_ACK) == {"executor"}
    assert _prophec_publishers(store, topics.ROBOT_POSE) == {"executor"}
    assert _prophec_publishers(store, topics.PATH) == {"executor"}
    assert _prophec_publishers(store, topics.SEARCH_REQUEST) == {"client"}
    assert _prophec_publishers(store, topics.CANCEL_REQUEST) == {"client", "sim", "planner", "executor"}
    assert _prophec_publishers(store, topics.SNAPSHOT_REQUEST) == {"planner", "executor"}
    assert _prophec_publishers(store, topics.ERRORS) == set(ENCLAVES)


def test_client_publishes_only_requests_cancels_errors_and_rclpy_topics(store: keystore.Keystore) -> None:
    publish = set(policy.role_rules(policy.role("client")).publish)
    prophec = {name for name in publish if name.startswith("rt/prophec/")}
    assert prophec == {"rt/prophec/search_request", "rt/prophec/cancel_request", "rt/prophec/errors"}
    grant = _grant(store, "/prophec/client")
    assert not grant.may_publish("rt/prophec/leaf_goal", DOMAIN)
    assert not grant.may_publish("rt/prophec/search_request", DOMAIN + 1)  # another domain: default DENY


def test_every_node_gets_what_rclpy_creates(store: keystore.Keystore) -> None:
    document = (store.enclave_dir("/prophec/planner") / "permissions.xml").read_text()
    for name in ("ros_discovery_info", "rt/rosout", "rt/parameter_events", "rr/planner/get_parametersReply",
                 "rq/planner/get_parametersRequest", "rq/planner/set_parametersRequest",
                 "rq/planner/get_type_descriptionRequest", "rr/planner/get_type_descriptionReply",
                 "rq/planner/change_stateRequest", "rt/planner/transition_event"):
        assert f"<topic>{name}</topic>" in document, name
    client = policy.role_rules(policy.role("client"))
    assert "rq/prophec_search/get_parametersRequest" in client.subscribe
    assert not any("change_state" in name for name in client.subscribe)  # not a lifecycle node


def test_namespace_moves_every_name(tmp_path: Path) -> None:
    rules = policy.role_rules(policy.role("planner"), "/robot1")
    assert "rt/robot1/prophec/leaf_goal" in rules.publish
    assert "rt/prophec/leaf_goal" not in rules.publish
    assert "rr/robot1/planner/get_parametersReply" in rules.publish
    assert "rt/rosout" in rules.publish  # absolute names stay
    renamed = policy.role_rules(policy.role("planner"), "/robot1", "planner2")
    assert "rq/robot1/planner2/get_parametersRequest" in renamed.subscribe


def test_permissions_validity_is_the_certificates(store: keystore.Keystore) -> None:
    cert = store.load_cert(store.enclave_dir("/prophec/sim") / "cert.pem")
    grant = _grant(store, "/prophec/sim")
    assert grant.not_before == cert.not_valid_before_utc and grant.not_after == cert.not_valid_after_utc
    assert grant.subject_name == cert.subject.rfc4514_string()


def test_domain_id_comes_from_ros_domain_id(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    made = keystore.create_keystore(tmp_path / "ks")
    assert ET.fromstring((made.enclaves / "governance.xml").read_bytes()).findtext(
        "domain_access_rules/domain_rule/domains/id") == "42"
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(KeystoreError, match="domain id 'x'"):
        keystore.create_enclave(tmp_path / "ks", "/prophec/planner")


def test_existing_enclave_keeps_its_identity(store: keystore.Keystore) -> None:
    folder = store.enclave_dir("/prophec/wildcard")
    before = (folder / "cert.pem").read_bytes()
    keystore.create_enclave(store.root, "/prophec/wildcard", DOMAIN)
    assert (folder / "cert.pem").read_bytes() == before


@pytest.mark.parametrize(("argv", "needle"), [
    (["create-enclave", "{nowhere}", "/prophec/planner"], "not a keystore"),
    (["create-enclave", "{ks}", "prophec/planner"], "must be an absolute name"),
    (["create-enclave", "{ks}", "/prophec/9planner"], "not a ROS name token"),
    (["create-permissions", "{ks}", "/prophec/planner", "pilot"], "unknown node role 'pilot'"),
    (["create-permissions", "{ks}", "/prophec/absent", "planner"], "enclave /prophec/absent does not exist"),
    (["create-permissions", "{ks}", "/prophec/planner", "planner", "--namespace", "robot 1"], "namespace"),
    (["create-permissions", "{ks}", "/prophec/planner", "planner", "--node-name", "a/b"], "node name"),
    (["--domain-id", "999", "create-keystore", "{fresh}"], "outside 0..232"),
    (["create-keystore", "{ks}"], "already a keystore"),
])
def test_cli_bad_input_prints_one_line_and_exits_2(store: keystore.Keystore, tmp_path: Path, argv: list[str],
                                                   needle: str) -> None:
    places = {"ks": str(store.root), "nowhere": str(tmp_path / "none"), "fresh": str(tmp_path / "fresh")}
    out, err = io.StringIO(), io.StringIO()
    code = cli.main([a.format(**places) for a in argv], out, err)
    assert code == cli.EXIT_BAD_INPUT
    lines = err.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("prophec_security: error:") and needle in lines[0], lines
    assert "Traceback" not in err.getvalue()


def test_cli_makes_a_keystore_end_to_end(tmp_path: Path) -> None:
    root = tmp_path / "ks"
    out = io.StringIO()
    assert cli.main(["--domain-id", "3", "create-keystore", str(root)], out, io.StringIO()) == 0
    assert cli.main(["--domain-id", "3", "create-enclave", str(root), "/robot1/prophec/executor"], out, io.StringIO()) == 0
    assert cli.main(["--domain-id", "3", "create-permissions", str(root), "/robot1/prophec/executor", "executor",
                     "--namespace", "/robot1"], out, io.StringIO()) == 0
    assert "permissions of /robot1/prophec/executor as executor" in out.getvalue()
    grant = _grant(keystore.Keystore(root), "/robot1/prophec/executor")
    assert grant.may_publish("rt/robot1/prophec/arrival", 3)
    assert not grant.may_publish("rt/prophec/arrival", 3)
    roles = io.StringIO()
    assert cli.main(["roles"], roles, io.StringIO()) == 0
    assert "planner (node planner)" in roles.getvalue()


def test_console_script_runs_as_a_process(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "prophec_msgs_py.security.cli", "create-enclave",
                             str(tmp_path / "none"), "/prophec/planner"], capture_output=True, text=True, timeout=120,
                            check=False)
    assert result.returncode == cli.EXIT_BAD_INPUT
    assert result.stderr.count("\n") == 1 and "not a keystore" in result.stderr


def test_create_suite_gives_every_node_its_role(tmp_path: Path) -> None:
    root = tmp_path / "suite"
    out = io.StringIO()
    assert cli.main(["--domain-id", str(DOMAIN), "create-suite", str(root), "--namespace", "/robot1"], out,
                    io.StringIO()) == 0
    made = keystore.Keystore(root)
    expected = sorted(f"/prophec/{r.node_name}" for r in policy.NODE_ROLES.values())
    assert made.enclave_names() == expected
    assert out.getvalue().splitlines() == [f"enclave /prophec/{r.node_name}" for r in policy.NODE_ROLES.values()]
    assert _grant(made, "/prophec/household_sim").may_publish("rt/robot1/prophec/map", DOMAIN)
    assert not _grant(made, "/prophec/prophec_search").may_publish("rt/robot1/prophec/map", DOMAIN)
    ca_before = (root / "public/ca.cert.pem").read_bytes()
    assert sorted(keystore.create_suite(root, "/robot1", DOMAIN)) == expected
    assert (root / "public/ca.cert.pem").read_bytes() == ca_before  # an existing keystore is kept

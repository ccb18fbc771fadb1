"""The DDS Security keystore of the HIL graph (issue 14 item 1), without ROS 2.

Truths independent of the code under test: OpenSSL's own command line verifies every
certificate and S/MIME signature (``openssl verify``, ``openssl smime -verify``) and extracts the
signed documents; what a role may publish is evaluated from those extracted documents with
``fnmatch`` (the DDS-Security topic-expression rule); the file layout is the one sros2's
``create_keystore`` / ``create_enclave`` write (listed from sros2 Jazzy, checked against the real
sros2 in test_ros2_security.py). Whether the real Cyclone DDS accepts and enforces it is
test/test_ros2_security.py's job.
"""
from __future__ import annotations

import fnmatch
import os
import shutil
import stat
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import _dds_helpers as helpers

pytest.importorskip('cryptography')

from panto_ros import security  # noqa: E402

OPENSSL = shutil.which('openssl')
needs_openssl = pytest.mark.skipif(OPENSSL is None, reason='no openssl command line')

#: Files of an sros2 (Jazzy) enclave folder.
SROS2_ENCLAVE_FILES = {'cert.pem', 'key.pem', 'permissions.xml', 'permissions.p7s',
                       'identity_ca.cert.pem', 'permissions_ca.cert.pem', 'governance.p7s'}


@pytest.fixture(scope='module')
def keystore(tmp_path_factory) -> Path:
    ks = tmp_path_factory.mktemp('ks') / 'keystore'
    security.create_keystore(ks)
    security.create_enclave(ks, '/panto/rogue', role='view')
    return ks


def _smime_content(p7s: Path, ca: Path) -> bytes | None:
    """The signed document if OpenSSL verifies ``p7s`` against ``ca``, else None."""
    r = subprocess.run([OPENSSL, 'smime', '-verify', '-in', str(p7s), '-CAfile', str(ca),
                        '-purpose', 'any', '-text'], capture_output=True, timeout=30)
    return r.stdout if r.returncode == 0 else None



def _may(perm_xml: bytes, what: str, dds_topic: str) -> bool:
    root = ET.fromstring(perm_xml)
    assert root.find('permissions/grant/default').text == 'DENY'
    return any(fnmatch.fnmatchcase(dds_topic, t.text)
               for rule in root.iter('allow_rule') for sec in rule.iter(what)
               for t in sec.iter('topic'))


def test_layout_is_sros2s_and_keys_are_private(keystore: Path) -> None:
    assert security.list_enclaves(keystore) == sorted(list(security.HIL_ENCLAVES) + ['/panto/rogue'])
    for name in security.list_enclaves(keystore):
        d = security.enclave_dir(keystore, name)
        assert {p.name for p in d.iterdir()} == SROS2_ENCLAVE_FILES
        for link in ('identity_ca.cert.pem', 'permissions_ca.cert.pem', 'governance.p7s'):
            assert (d / link).is_symlink() and not os.path.isabs(os.readlink(d / link))
        assert stat.S_IMODE((d / 'key.pem').stat().st_mode) == 0o600
        assert security.check_enclave(keystore, name) == d
    for f in ('public/identity_ca.cert.pem', 'public/permissions_ca.cert.pem',
              'private/identity_ca.key.pem', 'private/permissions_ca.key.pem',
              'enclaves/governance.xml', 'enclaves/governance.p7s'):
        assert (keystore / f).is_file(), f
    assert stat.S_IMODE((keystore / 'private').stat().st_mode) == 0o700
    assert 'damper_node' not in ' '.join(security.list_enclaves(keystore))


@needs_openssl
def test_openssl_verifies_certificates_and_signatures(keystore: Path) -> None:
    ica, pca = keystore / 'public/identity_ca.cert.pem', keystore / 'public/permissions_ca.cert.pem'
    gov = _smime_content(keystore / 'enclaves/governance.p7s', pca)
    assert gov is not None and gov.replace(b'\r\n', b'\n') == \
        (keystore / 'enclaves/governance.xml').read_bytes()
    assert _smime_content(keystore / 'enclaves/governance.p7s', ica) is None   # two CAs
    for name in security.list_enclaves(keystore):
        d = security.enclave_dir(keystore, name)
        r = subprocess.run([OPENSSL, 'verify', '-CAfile', str(ica), str(d / 'cert.pem')],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stdout + r.stderr
        subj = subprocess.run([OPENSSL, 'x509', '-noout', '-subject', '-in', str(d / 'cert.pem')],
                              capture_output=True, text=True, timeout=30).stdout
        assert subj.strip().replace(' ', '') == f'subject=CN={name}'
        perm = _smime_content(d / 'permissions.p7s', pca)
        assert perm is not None
        assert ET.fromstring(perm).find('permissions/grant/subject_name').text == f'CN={name}'


@needs_openssl
def test_only_the_simulator_commands_the_bench(keystore: Path) -> None:
    pca = keystore / 'public/permissions_ca.cert.pem'
    perms = {name.rsplit('/', 1)[-1]: _smime_content(
        security.enclave_dir(keystore, name) / 'permissions.p7s', pca)
        for name in security.list_enclaves(keystore)}
    writers = {t: sorted(n for n, p in perms.items() if _may(p, 'publish', t)) for t in (
        'rt/panto/damper/kinematics', 'rt/panto/damper/force', 'rt/panto/bench/status',
        'rt/panto/bench/fault', 'rt/panto/estop', 'rt/clock', 'rq/damper_bridge_node/'
        'set_parametersRequest')}
    assert writers['rt/panto/damper/kinematics'] == ['sim_node']
    assert writers['rt/panto/damper/force'] == ['damper_bridge_node']
    assert writers['rt/panto/bench/status'] == writers['rt/panto/bench/fault'] == \
        ['damper_bridge_node']
    assert writers['rt/panto/estop'] == [] and writers['rt/clock'] == ['sim_node']
    assert writers['rq/damper_bridge_node/set_parametersRequest'] == []     # no service client
    for reader in ('recorder_node', 'view', 'rogue'):
        assert _may(perms[reader], 'subscribe', 'rt/panto/damper/kinematics')
        assert not any(_may(perms[reader], 'publish', f'rt/panto/{t}') for t in (
            'damper/kinematics', 'damper/force', 'bench/status', 'sim/status'))
    assert _may(perms['damper_bridge_node'], 'subscribe', 'rt/panto/damper/kinematics')


def test_governance_refuses_strangers_and_encrypts_the_hil_topics(keystore: Path) -> None:
    root = ET.fromstring((keystore / 'enclaves/governance.xml').read_bytes())
    rule = root.find('domain_access_rules/domain_rule')
    assert rule.find('allow_unauthenticated_participants').text == 'false'
    assert rule.find('enable_join_access_control').text == 'true'
    rng = rule.find('domains/id_range')
    assert int(rng.find('min').text) == 0 and int(rng.find('max').text) >= helpers.DOMAIN_ID

    def first(topic: str) -> ET.Element:          # the first matching rule applies (§9.4.1.2.6)
        return next(r for r in rule.iter('topic_rule')
                    if fnmatch.fnmatchcase(topic, r.find('topic_expression').text))
    for topic in ('rt/panto/damper/kinematics', 'rt/panto/damper/force', 'rt/panto/bench/status',
                  'rt/clock'):
        r = first(topic)
        assert r.find('data_protection_kind').text == 'ENCRYPT', topic
        assert r.find('metadata_protection_kind').text == 'ENCRYPT', topic
        assert r.find('enable_write_access_control').text == 'true'
        assert r.find('enable_read_access_control').text == 'true'
    assert first('rt/rosout').find('enable_write_access_control').text == 'true'


def test_refusals_name_what_is_wrong(tmp_path: Path, keystore: Path) -> None:
    cli = [sys.executable, '-m', 'panto_ros.cli', 'security']
    env = helpers.child_env()
    r = subprocess.run(cli + ['init', str(keystore)], capture_output=True, text=True, env=env,
                       timeout=60)
    assert r.returncode == 2 and 'already holds a keystore' in r.stderr
    r = subprocess.run(cli + ['enclave', str(keystore), '/panto/intruder'], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 2 and "no role 'intruder'" in r.stderr
    r = subprocess.run(cli + ['enclave', str(tmp_path), '/panto/sim_node'], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 2 and 'not a keystore' in r.stderr and 'panto security init' in r.stderr
    with pytest.raises(security.SecurityError, match='absolute ROS namespace'):
        security.enclave_dir(keystore, 'panto/sim_node')
    with pytest.raises(security.SecurityError, match='missing .*damper_node'):
        security.check_enclave(keystore, '/panto/damper_node')
    leaky = tmp_path / 'ks2'
    security.create_keystore(leaky, enclaves=['/panto/sim_node'])
    os.chmod(security.enclave_dir(leaky, '/panto/sim_node') / 'key.pem', 0o644)
    with pytest.raises(security.SecurityError, match='readable by other users'):
        security.check_enclave(leaky, '/panto/sim_node')


@pytest.mark.dds
def test_dds_backend_refuses_to_run_secured(tmp_path: Path, keystore: Path) -> None:
    """A node asked for security must never run unsecured; panto launch refuses up front.

    With the PyPI wheel (no security plugins); the 0.10.2 binding that can is test_security_dds.py's.
    """
    pytest.importorskip('cyclonedds')
    if security.dds_binding_can_secure():
        pytest.skip('this cyclonedds binding can secure a participant (test_security_dds.py)')
    env = helpers.child_env(ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce',
                            ROS_SECURITY_KEYSTORE=str(keystore))
    r = subprocess.run([sys.executable, '-m', 'panto_ros.nodes.catenary_node', '--ros-args',
                        '--enclave', '/panto/catenary_node'], capture_output=True, text=True,
                       env=env, timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr       # run_main: a middleware error
    assert 'cannot create the secured DDS participant' in r.stderr, r.stderr
    assert 'not available in this Cyclone DDS binding' in r.stderr and 'rclpy' in r.stderr
    out = tmp_path / 'run'
    r = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'launch', 'hil', '--duration', '1',
                        '--out', str(out), '--secure', str(keystore), '--no-progress'],
                       capture_output=True, text=True, env=helpers.child_env(), timeout=60)
    assert r.returncode == 2 and 'needs the rclpy backend' in r.stderr, r.stderr
    assert not out.exists()

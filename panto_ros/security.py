"""DDS Security for the HIL graph (issue 14 item 1): keystore, enclaves, governance, permissions.

The bench moves only on commands from its own simulator. DDS Security (OMG DDS-Security 1.1,
as ROS 2 uses it through SROS2) gives every node process a certificate (authentication), a
signed list of the topics it may publish and subscribe (access control) and encrypts the HIL
topics on the wire. This module writes the *same keystore layout* as ``ros2 security
create_keystore`` / ``create_enclave`` (sros2, Jazzy), so either tool can read what the other
wrote, but with the project's own governance and per-node permissions instead of sros2's
allow-everything default::

    KEYSTORE/
      public/identity_ca.cert.pem  public/permissions_ca.cert.pem   (two CAs, unlike sros2's one)
      private/identity_ca.key.pem  private/permissions_ca.key.pem   (0600; keep off the bench PC)
      enclaves/governance.xml  enclaves/governance.p7s             (signed by the permissions CA)
      enclaves/panto/<node>/cert.pem key.pem permissions.xml permissions.p7s
                            identity_ca.cert.pem permissions_ca.cert.pem governance.p7s (symlinks)

Governance (:func:`governance_xml`): unauthenticated participants are refused, joining needs
permissions, discovery and liveliness are encrypted, every RTPS message is signed; the HIL
topics (``rt/panto/*``, ``rt/clock``) have read and write access control and their data and
metadata encrypted (AES-GCM); every other topic has access control and is signed.

Permissions (:data:`ROLES`, :func:`permissions_xml`): a node's role is the last part of its
enclave name. Only ``sim_node`` may publish ``/panto/damper/kinematics`` (the bench command),
only ``damper_bridge_node`` ``/panto/damper/force`` and the ``/panto/bench/*`` topics,
``recorder_node`` and ``view`` read everything and publish no HIL topic. Every role may serve
ROS services (parameters, type descriptions) but none may *call* one (publish ``rq/*``), so an
authenticated reader cannot set the bridge's parameters either. A keystore made here serves
every ROS domain id 0..230 (Cyclone 0.10.2 refuses a governance with 232: "Can not parse governance file").

Keys are generated with the ``cryptography`` package as sros2 does (EC P-256, SHA-256, 10-year
validity, S/MIME detached signatures); they never belong in the repository. Command line:
``panto security init KEYSTORE`` and ``panto security enclave KEYSTORE NAME [--role ROLE]``.
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import re
import stat
import tempfile
from dataclasses import dataclass
from typing import Iterable, Sequence
from xml.sax.saxutils import escape

from panto_ros.errors import PantoError

__all__ = [
    'SecurityError', 'Role', 'ROLES', 'HIL_ENCLAVES', 'ENCLAVE_PREFIX', 'DOMAIN_RANGE',
    'create_keystore', 'create_enclave', 'governance_xml', 'permissions_xml', 'enclave_dir',
    'check_enclave', 'list_enclaves', 'node_enclave', 'ros_security_env', 'SECURITY_ENV',
    'cyclone_security_xml', 'security_enabled', 'dds_binding_can_secure', 'RejectionLog',
    'add_arguments', 'main',
]

_KS_PUBLIC, _KS_PRIVATE, _KS_ENCLAVES = 'public', 'private', 'enclaves'
#: Namespace of the project's enclaves (``/panto/sim_node`` ...).
ENCLAVE_PREFIX = '/panto'
#: ROS domain ids a keystore serves (Cyclone parses at most 230 in a security document).
DOMAIN_RANGE = (0, 230)
#: Validity of the certificates [days] (sros2's value).
VALIDITY_DAYS = 3650
#: Environment of a secured ROS 2 process (rcl reads it at ``rclpy.init``).
SECURITY_ENV = ('ROS_SECURITY_ENABLE', 'ROS_SECURITY_STRATEGY', 'ROS_SECURITY_KEYSTORE')


class SecurityError(PantoError, ValueError):
    """A keystore or enclave is missing, malformed, or refused."""


@dataclass(frozen=True)
class Role:
    """What one node may do: ROS topic names (or ``fnmatch`` patterns) it may publish/subscribe."""

    publish: tuple[str, ...]
    subscribe: tuple[str, ...]
    doc: str


_KIN, _FORCE = '/panto/damper/kinematics', '/panto/damper/force'
_BENCH = ('/panto/bench/status', '/panto/bench/temperature', '/panto/bench/fault',
          '/panto/bench/delay')
_ALL = ('/panto/*', '/clock')

#: The project's roles; an enclave ``/panto/<role>`` gets the role of its last part.
ROLES: dict[str, Role] = {
    'sim_node': Role(
        (_KIN, '/panto/framework/state', '/panto/head/state', '/panto/contact/force',
         '/panto/sim/status', '/panto/sim/timing', '/clock'),
        (_FORCE, '/panto/catenary/stiffness', '/panto/recorder/status'),
        'the simulator: the only writer of the bench command (damper kinematics)'),
    'catenary_node': Role(('/panto/catenary/stiffness',), ('/clock',), 'catenary stiffness'),
    'damper_bridge_node': Role(
        (_FORCE,) + _BENCH, (_KIN, '/panto/estop', '/panto/sim/status', '/clock'),
        'the bench bridge: the only writer of the damper force and the bench topics'),
    'recorder_node': Role(('/panto/recorder/status',), _ALL, 'recorder: reads everything'),
    'view': Role((), _ALL, 'panto view, ros2 topic echo: read-only'),
    'operator': Role(('/panto/estop',), _ALL, 'an operator console: may request the e-stop'),
    'damper_node': Role((_FORCE,), (_KIN, '/clock'),
                        'virtual damper of the sim graph (never in a HIL keystore: it may write '
                        'the force the simulator takes as the bench\'s)'),
}
#: Enclaves ``panto security init`` creates: the HIL graph (no damper_node).
HIL_ENCLAVES = tuple(f'{ENCLAVE_PREFIX}/{n}' for n in (
    'sim_node', 'catenary_node', 'damper_bridge_node', 'recorder_node', 'view'))
#: What every role may do besides its own topics: log, parameter events, serve services
#: (``rq`` in, ``rr`` out), the ROS graph topic. Calling a service (``rq`` out) is not granted.
_COMMON_PUBLISH = ('rt/rosout', 'rt/parameter_events', 'rr/*Reply', 'ros_discovery_info')
_COMMON_SUBSCRIBE = ('rt/parameter_events', 'rq/*Request', 'ros_discovery_info')
#: Topics whose data and metadata governance encrypts (DDS names).
PROTECTED_TOPICS = ('rt/panto/*', 'rt/clock')


def _dds(name: str) -> str:
    """ROS topic name -> DDS topic name (``/a/b`` -> ``rt/a/b``)."""
    return 'rt' + name if name.startswith('/') else name


def _check_name(name: str) -> str:
    """Validate an enclave name (a ROS namespace: ``/a/b``, [A-Za-z0-9_] parts)."""
    parts = name.split('/')
    if (not name.startswith('/') or name.endswith('/') or len(parts) < 2
            or any(not p or not (p.replace('_', 'a').isalnum() and p.isascii())
                   or p[0].isdigit() for p in parts[1:])):
        raise SecurityError(f'enclave name {name!r}: expected an absolute ROS namespace such as '
                            f'{ENCLAVE_PREFIX}/sim_node')
    return name


def _domains_xml(domains: tuple[int, int], indent: str) -> str:
    lo, hi = domains
    if not 0 <= lo <= hi <= 230:
        raise SecurityError(f'domain range {domains}: must be within 0..230')
    inner = (f'<id>{lo}</id>' if lo == hi else
             f'<id_range><min>{lo}</min><max>{hi}</max></id_range>')
    return f'{indent}<domains>{inner}</domains>\n'


def governance_xml(domains: tuple[int, int] = DOMAIN_RANGE) -> str:
    """The governance document (OMG DDS-Security 1.1 §9.4.1.2; see the module docstring)."""
    rules = []
    for expr, kind in [(t, 'ENCRYPT') for t in PROTECTED_TOPICS] + [('*', 'SIGN')]:
        rules.append(
            '        <topic_rule>\n'
            f'          <topic_expression>{escape(expr)}</topic_expression>\n'
            '          <enable_discovery_protection>true</enable_discovery_protection>\n'
            '          <enable_liveliness_protection>true</enable_liveliness_protection>\n'
            '          <enable_read_access_control>true</enable_read_access_control>\n'
            '          <enable_write_access_control>true</enable_write_access_control>\n'
            f'          <metadata_protection_kind>{kind}</metadata_protection_kind>\n'
            f'          <data_protection_kind>{kind}</data_protection_kind>\n'
            '        </topic_rule>\n')
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation='
        '"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">\n'
        '  <domain_access_rules>\n    <domain_rule>\n'
        + _domains_xml(domains, '      ') +
        '      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>\n'
        '      <enable_join_access_control>true</enable_join_access_control>\n'
        '      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>\n'
        '      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>\n'
        '      <rtps_protection_kind>SIGN</rtps_protection_kind>\n'
        '      <topic_access_rules>\n' + ''.join(rules) + '      </topic_access_rules>\n'
        '    </domain_rule>\n  </domain_access_rules>\n</dds>\n')


def _topics(names: Iterable[str]) -> str:
    return ''.join(f'            <topic>{escape(n)}</topic>\n' for n in names)


def permissions_xml(enclave: str, role: Role, not_before: datetime.datetime,
                    not_after: datetime.datetime, domains: tuple[int, int] = DOMAIN_RANGE) -> str:
    """The permissions document of one enclave (OMG DDS-Security 1.1 §9.4.1.3), default DENY.

    The subject is ``CN=<enclave>``, the subject of the enclave's certificate (as sros2).
    """
    publish = [_dds(t) for t in role.publish] + list(_COMMON_PUBLISH)
    subscribe = [_dds(t) for t in role.subscribe] + list(_COMMON_SUBSCRIBE)
    fmt = '%Y-%m-%dT%H:%M:%S'
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation='
        '"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">\n'
        '  <permissions>\n'
        f'    <grant name="{escape(enclave)}">\n'
        f'      <subject_name>CN={escape(enclave)}</subject_name>\n'
        f'      <validity><not_before>{not_before.strftime(fmt)}</not_before>'
        f'<not_after>{not_after.strftime(fmt)}</not_after></validity>\n'
        '      <allow_rule>\n' + _domains_xml(domains, '        ') +
        '        <publish>\n          <topics>\n' + _topics(publish) + '          </topics>\n'
        '        </publish>\n'
        '        <subscribe>\n          <topics>\n' + _topics(subscribe) + '          </topics>\n'
        '        </subscribe>\n'
        '      </allow_rule>\n'
        '      <default>DENY</default>\n'
        '    </grant>\n  </permissions>\n</dds>\n')


# -- keys, certificates, signatures (the cryptography package, as sros2) ------------------------
def _crypto():
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.hazmat.primitives.serialization import pkcs7
    except ImportError as err:      # pragma: no cover - a dependency of the 'security' extra
        raise SecurityError(f'the cryptography package is needed for a keystore ({err}); '
                            "pip install 'cryptography>=38' (Debian/Ubuntu: python3-cryptography)"
                            ) from None
    return x509, hashes, serialization, ec, pkcs7


def _utcnow() -> datetime.datetime:
    return datetime.datetime.now(datetime.timezone.utc).replace(tzinfo=None, microsecond=0)


def _key_and_cert(common_name: str, *, ca: bool, issuer=None, issuer_key=None):
    """EC P-256 key and X.509 certificate (DDS-Security §9.3.1: prime256v1, SHA-256)."""
    x509, hashes, _ser, ec, _p7 = _crypto()
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(x509.oid.NameOID.COMMON_NAME, common_name)])
    now = _utcnow()
    cert = (x509.CertificateBuilder()
            .subject_name(subject)
            .issuer_name(issuer.subject if issuer is not None else subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(days=1))
            .not_valid_after(now + datetime.timedelta(days=VALIDITY_DAYS))
            .add_extension(x509.BasicConstraints(ca=ca, path_length=1 if ca else None),
                           critical=ca)
            .sign(issuer_key if issuer_key is not None else key, hashes.SHA256()))
    return key, cert


def _write_private(path: pathlib.Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'wb') as fh:
        fh.write(data)
    os.chmod(path, 0o600)


def _key_pem(key) -> bytes:
    _x, _h, ser, _e, _p = _crypto()
    return key.private_bytes(ser.Encoding.PEM, ser.PrivateFormat.PKCS8, ser.NoEncryption())


def _cert_pem(cert) -> bytes:
    _x, _h, ser, _e, _p = _crypto()
    return cert.public_bytes(ser.Encoding.PEM)


def _load_ca(keystore: pathlib.Path, which: str):
    x509, _h, ser, _e, _p = _crypto()
    cert_path = keystore / _KS_PUBLIC / f'{which}.cert.pem'
    key_path = keystore / _KS_PRIVATE / f'{which}.key.pem'
    for p in (cert_path, key_path):
        if not p.is_file():
            raise SecurityError(f'{keystore}: not a keystore (missing {p.relative_to(keystore)}); '
                                f'make one with: panto security init {keystore}')
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    key = ser.load_pem_private_key(key_path.read_bytes(), None)
    return cert, key


def _smime_sign(cert, key, data: bytes) -> bytes:
    """Detached S/MIME signature (text/plain), the format Cyclone's access control reads."""
    _x, hashes, ser, _e, pkcs7 = _crypto()
    return (pkcs7.PKCS7SignatureBuilder().set_data(data).add_signer(cert, key, hashes.SHA256())
            .sign(ser.Encoding.SMIME, [pkcs7.PKCS7Options.Text,
                                       pkcs7.PKCS7Options.DetachedSignature]))


def _cert_validity(cert) -> tuple[datetime.datetime, datetime.datetime]:
    before = getattr(cert, 'not_valid_before_utc', None) or cert.not_valid_before
    after = getattr(cert, 'not_valid_after_utc', None) or cert.not_valid_after
    return before.replace(tzinfo=None), after.replace(tzinfo=None)


def _symlink(target: pathlib.Path, link: pathlib.Path) -> None:
    rel = os.path.relpath(target, link.parent)
    if link.is_symlink() or link.exists():
        link.unlink()
    os.symlink(rel, link)


def create_keystore(keystore: str | os.PathLike, *, domains: tuple[int, int] = DOMAIN_RANGE,
                    enclaves: Sequence[str] = HIL_ENCLAVES) -> pathlib.Path:
    """Create a keystore: identity CA, permissions CA, signed governance, and ``enclaves``.

    Raises
    ------
    SecurityError
        The folder already holds a keystore (nothing is overwritten).
    """
    ks = pathlib.Path(keystore).absolute()
    if (ks / _KS_PRIVATE).exists() or (ks / _KS_ENCLAVES / 'governance.p7s').exists():
        raise SecurityError(f'{ks} already holds a keystore; nothing was changed')
    for sub in (_KS_PUBLIC, _KS_PRIVATE, _KS_ENCLAVES):
        (ks / sub).mkdir(parents=True, exist_ok=True)
    os.chmod(ks / _KS_PRIVATE, 0o700)
    for which, cn in (('identity_ca', 'panto_ros identity CA'),
                      ('permissions_ca', 'panto_ros permissions CA')):
        key, cert = _key_and_cert(cn, ca=True)
        _write_private(ks / _KS_PRIVATE / f'{which}.key.pem', _key_pem(key))
        (ks / _KS_PUBLIC / f'{which}.cert.pem').write_bytes(_cert_pem(cert))
    gov = governance_xml(domains).encode()
    (ks / _KS_ENCLAVES / 'governance.xml').write_bytes(gov)
    pcert, pkey = _load_ca(ks, 'permissions_ca')
    (ks / _KS_ENCLAVES / 'governance.p7s').write_bytes(_smime_sign(pcert, pkey, gov))
    for name in enclaves:
        create_enclave(ks, name, domains=domains)
    return ks


def enclave_dir(keystore: str | os.PathLike, enclave: str) -> pathlib.Path:
    """The folder of an enclave in a keystore (``KEYSTORE/enclaves/panto/sim_node``)."""
    return pathlib.Path(keystore).absolute() / _KS_ENCLAVES / _check_name(enclave).lstrip('/')


def create_enclave(keystore: str | os.PathLike, enclave: str, role: str | None = None, *,
                   domains: tuple[int, int] = DOMAIN_RANGE) -> pathlib.Path:
    """Create (or renew) an enclave: key, certificate (identity CA), signed permissions.

    ``role`` (a key of :data:`ROLES`) defaults to the enclave name's last part.

    Raises
    ------
    SecurityError
        Not a keystore, a malformed name, or no such role.
    """
    ks = pathlib.Path(keystore).absolute()
    role = role or enclave.rsplit('/', 1)[-1]
    if role not in ROLES:
        raise SecurityError(f'enclave {enclave!r}: no role {role!r}; give --role, one of '
                            f'{", ".join(ROLES)}')
    icert, ikey = _load_ca(ks, 'identity_ca')
    pcert, pkey = _load_ca(ks, 'permissions_ca')
    d = enclave_dir(ks, enclave)
    d.mkdir(parents=True, exist_ok=True)
    key, cert = _key_and_cert(enclave, ca=False, issuer=icert, issuer_key=ikey)
    _write_private(d / 'key.pem', _key_pem(key))
    (d / 'cert.pem').write_bytes(_cert_pem(cert))
    perm = permissions_xml(enclave, ROLES[role], *_cert_validity(cert), domains=domains).encode()
    (d / 'permissions.xml').write_bytes(perm)
    (d / 'permissions.p7s').write_bytes(_smime_sign(pcert, pkey, perm))
    for name in ('identity_ca.cert.pem', 'permissions_ca.cert.pem'):
        _symlink(ks / _KS_PUBLIC / name, d / name)
    _symlink(ks / _KS_ENCLAVES / 'governance.p7s', d / 'governance.p7s')
    return d


_ENCLAVE_FILES = ('identity_ca.cert.pem', 'cert.pem', 'key.pem', 'permissions_ca.cert.pem',
                  'governance.p7s', 'permissions.p7s')


def check_enclave(keystore: str | os.PathLike, enclave: str) -> pathlib.Path:
    """Refuse a keystore/enclave a secured node could not start from; return the enclave folder.

    Raises
    ------
    SecurityError
        A file is missing, or a private key is readable by others.
    """
    d = enclave_dir(keystore, enclave)
    missing = [f for f in _ENCLAVE_FILES if not (d / f).is_file()]
    if missing:
        raise SecurityError(f'enclave {enclave} in keystore {keystore}: missing {", ".join(missing)} '
                            f'in {d} (panto security enclave {keystore} {enclave})')
    mode = (d / 'key.pem').stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SecurityError(f'{d / "key.pem"} is readable by other users (mode '
                            f'{stat.S_IMODE(mode):o}); chmod 600 it')
    return d


def list_enclaves(keystore: str | os.PathLike) -> list[str]:
    """Names of the enclaves of a keystore (folders holding a ``key.pem``)."""
    root = pathlib.Path(keystore).absolute() / _KS_ENCLAVES
    return sorted('/' + p.parent.relative_to(root).as_posix() for p in root.glob('**/key.pem'))


def node_enclave(node_name: str) -> str:
    """The enclave of a project node: ``/panto/<node_name>``."""
    return f'{ENCLAVE_PREFIX}/{node_name}'


def ros_security_env(keystore: str | os.PathLike) -> dict[str, str]:
    """Environment of a secured node (rcl: enforce, never fall back to an unsecured start)."""
    return {'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': 'Enforce',
            'ROS_SECURITY_KEYSTORE': str(pathlib.Path(keystore).absolute())}


def cyclone_security_xml(keystore: str | os.PathLike, enclave: str) -> str:
    """The ``<Security>`` element of a Cyclone DDS configuration for one enclave.

    The same files and plugins rmw_cyclonedds_cpp configures from ``ROS_SECURITY_*`` (plugin
    libraries ``dds_security_auth/ac/crypto``, which Cyclone loads by name).
    """
    d = check_enclave(keystore, enclave)

    def uri(name: str) -> str:
        return 'file:' + escape(str(d / name))
    lib = ('<Library path="dds_security_{0}" initFunction="init_{1}" '
           'finalizeFunction="finalize_{1}"/>')
    return ('<Security>'
            '<Authentication>' + lib.format('auth', 'authentication') +
            f'<IdentityCA>{uri("identity_ca.cert.pem")}</IdentityCA>'
            f'<IdentityCertificate>{uri("cert.pem")}</IdentityCertificate>'
            f'<PrivateKey>{uri("key.pem")}</PrivateKey></Authentication>'
            '<AccessControl>' + lib.format('ac', 'access_control') +
            f'<PermissionsCA>{uri("permissions_ca.cert.pem")}</PermissionsCA>'
            f'<Governance>{uri("governance.p7s")}</Governance>'
            f'<Permissions>{uri("permissions.p7s")}</Permissions></AccessControl>'
            '<Cryptographic>' + lib.format('crypto', 'crypto') + '</Cryptographic>'
            '</Security>')


def dds_binding_can_secure() -> bool:
    """Can the DDS backend's Cyclone binding run a secured participant?

    Not the PyPI wheel 0.11 and later (measured with 11.0.1: its C library refuses the
    ``<Security>`` element, "unknown element"); the 0.10.x binding built on a Cyclone DDS with
    the security plugins (Debian's ``libddsc0debian``) can. A 0.10.x binding without them fails
    when the participant is created, with a clear error (:mod:`panto_ros.middleware.dds_backend`).
    """
    from panto_ros.middleware.dds_compat import binding_version
    return (0, 0) < binding_version() < (0, 11)


def security_enabled() -> bool:
    """Is this process asked to run secured (``ROS_SECURITY_ENABLE=true``, as rcl reads it)?"""
    return os.environ.get('ROS_SECURITY_ENABLE', '').strip().lower() == 'true'


#: What Cyclone's discovery trace says when DDS Security refuses a remote entity (0.10.2).
_REJECTIONS = (
    (re.compile(r'Non secure remote (?:writer|reader) ([0-9a-f]+:[0-9a-f]+:[0-9a-f]+):'),
     'unauthenticated participant'),
    (re.compile(r'Could not get remote participant ([0-9a-f]+:[0-9a-f]+:[0-9a-f]+):\S+ '
                r'permissions from plugin: (.{0,160})'), 'invalid permissions'),
    (re.compile(r'remote participant ([0-9a-f]+:[0-9a-f]+:[0-9a-f]+):\S+ .*(?:not allowed|'
                r'denied)'), 'refused'),
    (re.compile(r'(?:remote|proxy) (?:writer|reader) ([0-9a-f]+:[0-9a-f]+:[0-9a-f]+):\S+ .*'
                r'not allowed'), 'endpoint not allowed'),
)


class RejectionLog:
    """The remote participants DDS Security refused, read from Cyclone's discovery trace.

    The security plugins refuse silently (nothing reaches the node's API: an unauthenticated or
    unpermitted writer is never matched), so a secured node that must *report* who tried -- the
    bench bridge -- has Cyclone write its ``discovery`` trace to a file
    (:data:`panto_ros.middleware.loopback.TRACE_ENV`, set by :meth:`for_this_process` before
    the middleware starts) and reads the new lines of it in its status timer (:meth:`poll`).

    Parameters
    ----------
    path : str
        The trace file.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self._offset = 0
        self._partial = b''
        self.rejected: dict[str, str] = {}      # participant GUID prefix -> why
        self.owned = False                      # a temporary file of ours: removed by close()

    @classmethod
    def for_this_process(cls, run_dir: str = '') -> 'RejectionLog | None':
        """When security is enabled: trace into ``run_dir`` (or a temporary file) and read it.

        Call before the node is created. Returns None when security is off.
        """
        if not security_enabled():
            return None
        from panto_ros.middleware import loopback
        path = os.environ.get(loopback.TRACE_ENV, '')
        if not path:
            fd, path = tempfile.mkstemp(prefix='panto_dds_discovery_', suffix='.log',
                                        dir=run_dir or None)
            os.close(fd)
            os.environ[loopback.TRACE_ENV] = path
            log = cls(path)
            log.owned = True
            return log
        return cls(path)

    def close(self) -> None:
        """Remove the trace file if :meth:`for_this_process` made it."""
        if self.owned:
            try:
                os.unlink(self.path)
            except OSError:
                pass

    def poll(self) -> list[tuple[str, str]]:
        """Read what was appended since the last call; return the newly refused participants."""
        try:
            with open(self.path, 'rb') as fh:
                fh.seek(self._offset)
                chunk = fh.read(1 << 20)
        except OSError:
            return []
        self._offset += len(chunk)
        lines = (self._partial + chunk).split(b'\n')
        self._partial = lines.pop()
        new: list[tuple[str, str]] = []
        for raw in lines:
            line = raw.decode('utf-8', 'replace')
            for pattern, why in _REJECTIONS:
                m = pattern.search(line)
                if m and m.group(1) not in self.rejected:
                    detail = f'{why}: {m.group(2).strip()}' if m.lastindex and m.lastindex > 1 \
                        else why
                    self.rejected[m.group(1)] = detail
                    new.append((m.group(1), detail))
                    break
        return new

    def status(self) -> dict[str, object]:
        """Keys ``security.rejected`` (count) and ``security.rejected_participants``."""
        return {'security.enforced': True, 'security.rejected': len(self.rejected),
                'security.rejected_participants': ','.join(
                    f'{g} ({why})' for g, why in self.rejected.items())}


# -- panto security ------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto security``."""
    sub = p.add_subparsers(dest='action', required=True, metavar='ACTION')
    i = sub.add_parser('init', help='create a keystore with the HIL enclaves '
                       f'({", ".join(HIL_ENCLAVES)})')
    i.add_argument('keystore')
    i.add_argument('--no-enclaves', action='store_true', help='only the CAs and the governance')
    e = sub.add_parser('enclave', help='create or renew one enclave (key, certificate, permissions)')
    e.add_argument('keystore')
    e.add_argument('name', help=f'enclave name, e.g. {ENCLAVE_PREFIX}/sim_node')
    e.add_argument('--role', default=None, choices=sorted(ROLES),
                   help="what it may do (default: the name's last part)")
    ls = sub.add_parser('list', help='list the enclaves of a keystore and their roles')
    ls.add_argument('keystore')


def main(args: argparse.Namespace) -> int:
    """``panto security init|enclave|list``."""
    if args.action == 'init':
        ks = create_keystore(args.keystore, enclaves=() if args.no_enclaves else HIL_ENCLAVES)
        print(f'keystore {ks}: identity CA, permissions CA, governance; enclaves: '
              f'{", ".join(list_enclaves(ks)) or "none"}')
        print(f'keep {ks / _KS_PRIVATE} off the bench PC and out of version control')
    elif args.action == 'enclave':
        d = create_enclave(args.keystore, args.name, args.role)
        print(f'enclave {args.name}: {d}')
    else:
        for name in list_enclaves(args.keystore):
            role = name.rsplit('/', 1)[-1]
            print(f'{name}\t{ROLES[role].doc if role in ROLES else "(role not from this tool)"}')
    return 0

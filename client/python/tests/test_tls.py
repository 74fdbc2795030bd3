"""The Python client over TLS and mutual TLS, with certificates made here by the openssl tool:
a CA the node's and the client's certificates come from, and a stranger CA for an intruder."""

import pathlib
import shutil
import subprocess
import tempfile
import unittest

import grpc

from rendernode_client import Node, RenderNodeError
from rendernoded_process import Daemon

KEY = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]


def openssl(directory, *args):
    subprocess.run(["openssl"] + list(args), cwd=directory, check=True, capture_output=True)


def make_certificates(d):
    (d / "san.ext").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    for ca in ("ca", "stranger"):
        openssl(d, "req", "-x509", *KEY, "-keyout", ca + ".key", "-out", ca + ".pem", "-days", "2",
                "-subj", "/CN=" + ca)
    for name, ca, ext in (("server", "ca", ["-extfile", "san.ext"]), ("client", "ca", []),
                          ("intruder", "stranger", [])):
        openssl(d, "req", *KEY, "-keyout", name + ".key", "-out", name + ".csr", "-subj",
                "/CN=" + name)
        openssl(d, "x509", "-req", "-in", name + ".csr", "-CA", ca + ".pem", "-CAkey", ca + ".key",
                "-CAcreateserial", "-out", name + ".pem", "-days", "2", *ext)


@unittest.skipIf(shutil.which("openssl") is None, "no openssl tool to make certificates")
class TlsTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.certs = pathlib.Path(tempfile.mkdtemp(prefix="rendernode-tls-"))
        make_certificates(cls.certs)
        c = cls.certs
        cls.daemon = Daemon(security='tls_cert = "%s"\ntls_key = "%s"\ntls_client_ca = "%s"' %
                            (c / "server.pem", c / "server.key", c / "ca.pem"))

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()
        shutil.rmtree(cls.certs, ignore_errors=True)

    def test_mutual_tls_admits_only_the_cas_clients(self):
        c = self.certs
        with Node(self.daemon.address, ca=c / "ca.pem", cert=c / "client.pem",
                  key=c / "client.key") as node:
            self.assertGreater(node.report().cores_total, 0)
        for options in ({"ca": c / "ca.pem"},  # no client certificate
                        {"ca": c / "ca.pem", "cert": c / "intruder.pem",
                         "key": c / "intruder.key"},  # one from another CA
                        {"ca": c / "stranger.pem", "cert": c / "client.pem",
                         "key": c / "client.key"},  # not trusting the node's CA
                        {}):  # plaintext
            with Node(self.daemon.address, timeout=10, **options) as node:
                with self.assertRaises(RenderNodeError, msg=str(options)) as e:
                    node.report()
                self.assertEqual(e.exception.code, grpc.StatusCode.UNAVAILABLE)

    def test_a_certificate_without_its_key_is_a_usage_error(self):
        with self.assertRaises(ValueError):
            Node(self.daemon.address, ca=self.certs / "ca.pem", cert=self.certs / "client.pem")


if __name__ == "__main__":
    unittest.main()

"""Reads the studio's key files that `beholder keys` made with pyzmq's own
certificate reader (zmq.auth.load_certificate) and proves them in a CURVE
handshake over loopback: a server with the beholder's pair and an allow
list (pyzmq's ZAP authenticator) of the clients' public keys; each client
connects with its own pair. Prints one line per client: `NAME delivered`
or `NAME refused`. Exits 1 on an unreadable file."""

import argparse
import os
import shutil
import sys
import tempfile

import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("dir", help="the keys directory")
    parser.add_argument("--admit", nargs="*", default=[], help="clients the server admits")
    parser.add_argument("--connect", nargs="+", required=True, help="clients that connect")
    args = parser.parse_args()
    if not zmq.has("curve"):
        sys.exit("this pyzmq's libzmq has no CURVE")
    server_public, server_secret = zmq.auth.load_certificate(os.path.join(args.dir, "beholder.key_secret"))
    if server_secret is None:
        sys.exit("beholder.key_secret holds no secret key")
    ctx = zmq.Context()
    auth = ThreadAuthenticator(ctx)
    auth.start()
    # The allow list: pyzmq's authenticator takes a directory of public
    # certificates; these are the admitted clients' own .key files.
    admitted = tempfile.mkdtemp()
    for name in args.admit:
        public, _ = zmq.auth.load_certificate(os.path.join(args.dir, name + ".key"))
        with open(os.path.join(admitted, name + ".key"), "w") as f:
            f.write('curve\n    public-key = "%s"\n' % public.decode())
    auth.configure_curve(domain="*", location=admitted)
    server = ctx.socket(zmq.PULL)
    server.curve_secretkey = server_secret
    server.curve_publickey = server_public
    server.curve_server = True
    port = server.bind_to_random_port("tcp://127.0.0.1")
    for name in args.connect:
        public, secret = zmq.auth.load_certificate(os.path.join(args.dir, name + ".key_secret"))
        client = ctx.socket(zmq.PUSH)
        client.curve_secretkey = secret
        client.curve_publickey = public
        client.curve_serverkey = server_public
        client.linger = 0
        client.connect("tcp://127.0.0.1:%d" % port)
        client.send_string(name)
        got = server.poll(1500)
        if got:
            print("%s delivered %s" % (name, server.recv_string()))
        else:
            print("%s refused" % name)
        client.close()
    auth.stop()
    server.close(linger=0)
    ctx.term()
    shutil.rmtree(admitted)


if __name__ == "__main__":
    main()

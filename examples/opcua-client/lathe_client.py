#!/usr/bin/env python3
"""A small OPC UA client of the lathe-avc gateway on asyncua (PyPI), used by tests/gateway.rs
and as an example. Every command prints JSON (one object, or one per line for `watch`).

  lathe_client.py cert  --dir D                      make the client certificate (D/client.der, D/client.pem)
  lathe_client.py read  --url U --dir D              browse Machine, read every variable in one Read
  lathe_client.py call  --url U --dir D METHOD [--double X ...] [--user NAME --password PW]
  lathe_client.py watch --url U --dir D --seconds S [--node PATH ...]
                                                     data changes of Online, State (and each
                                                     Machine.PATH) and the events
  lathe_client.py endpoints --url U                  the server's endpoints

Sessions are Basic256Sha256 SignAndEncrypt with the certificate of `cert` (the gateway must
trust it: copy D/client.der into the gateway's <pki_dir>/trusted/certs/)."""

import argparse
import asyncio
import json
import math
import sys
import time
from pathlib import Path

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

NAMESPACE = "urn:lathe-avc:machine"
APP_URI = "urn:lathe-avc:example-client"
#: Events the server queues for this client between two publishes.
EVENT_QUEUE = 100


def status_name(code):
    try:
        return ua.status_codes.get_name_and_doc(code)[0]
    except Exception:  # noqa: BLE001 - an unknown code is shown as a number
        return hex(code)


def client_for(args, user=None, password=None):
    client = Client(args.url, timeout=10)
    client.application_uri = APP_URI
    if user:
        client.set_user(user)
        client.set_password(password or "")
    return client


async def secure(client, args):
    d = Path(args.dir)
    await client.set_security(
        SecurityPolicyBasic256Sha256,
        str(d / "client.der"),
        str(d / "client.pem"),
        mode=ua.MessageSecurityMode.SignAndEncrypt,
    )


async def cmd_cert(args):
    d = Path(args.dir)
    client = Client("opc.tcp://localhost:4840")
    client.application_uri = APP_URI
    await client.setup_self_signed_certificate(d / "client.pem", d / "client.der")
    print(json.dumps({"cert": str(d / "client.der"), "key": str(d / "client.pem")}))


async def browse(node, path, variables, out):
    """Collects Machine's variables (path, node) and properties; methods go straight to `out`."""
    for child in await node.get_children():
        name = (await child.read_browse_name()).Name
        cls = await child.read_node_class()
        p = f"{path}.{name}" if path else name
        if cls == ua.NodeClass.Variable and name != "EngineeringUnits":
            entry = {"node_id": child.nodeid.to_string()}
            for prop in await child.get_properties():
                if (await prop.read_browse_name()).Name == "EngineeringUnits":
                    eu = await prop.read_value()
                    entry["unit"] = eu.DisplayName.Text
                    entry["unit_id"] = eu.UnitId
            out[p] = entry
            variables.append((p, child))
        elif cls == ua.NodeClass.Method:
            out[p] = {"method": True, "node_id": child.nodeid.to_string()}
        elif cls == ua.NodeClass.Object:
            await browse(child, p, variables, out)


async def walk(client, machine, out):
    """Every variable under Machine, its values read in ONE Read request: the gateway writes
    each update's nodes together, so one request sees one update (a value and the figure
    derived from it never come from two different windows)."""
    variables = []
    await browse(machine, "", variables, out)
    values = await client.read_attributes([n for _, n in variables], ua.AttributeIds.Value)
    for (p, _), dv in zip(variables, values):
        value = dv.Value.Value if dv.Value is not None else None
        # NaN (no data) and an infinite value (an unbounded depth limit) have no JSON form.
        if isinstance(value, float) and not math.isfinite(value):
            value = None
        out[p]["value"] = value
        out[p]["status"] = status_name(dv.StatusCode.value)
        out[p]["source_timestamp"] = dv.SourceTimestamp.timestamp() if dv.SourceTimestamp else None


class MachineSession:
    """A SignAndEncrypt session; `async with` gives (client, namespace index, Machine node)."""

    def __init__(self, args, user=None, password=None):
        self.args = args
        self.client = client_for(args, user, password)

    async def __aenter__(self):
        await secure(self.client, self.args)
        await self.client.connect()
        ns = await self.client.get_namespace_index(NAMESPACE)
        return self.client, ns, self.client.get_node(f"ns={ns};s=Machine")

    async def __aexit__(self, *exc):
        await self.client.disconnect()


async def cmd_read(args):
    async with MachineSession(args, args.user, args.password) as (client, ns, machine):
        out = {}
        await walk(client, machine, out)
        notifier = await machine.read_attribute(ua.AttributeIds.EventNotifier)
        print(json.dumps({"namespace_index": ns, "event_notifier": notifier.Value.Value, "nodes": out}))


async def cmd_call(args):
    async with MachineSession(args, args.user, args.password) as (client, ns, machine):
        try:
            inputs = [ua.Variant(x, ua.VariantType.Double) for x in args.double or []]
            await machine.call_method(f"{ns}:{args.method}", *inputs)
            status = "Good"
        except ua.UaStatusCodeError as e:
            status = status_name(e.code)
        print(json.dumps({"method": args.method, "status": status, "user": args.user}))


class Printer:
    def datachange_notification(self, node, val, data):
        name = node.nodeid.Identifier
        print(json.dumps({"t": time.time(), "node": name, "value": val}), flush=True)

    def event_notification(self, event):
        message = event.Message.Text if event.Message else None
        print(json.dumps({"t": time.time(), "event": message, "severity": event.Severity}), flush=True)

    def status_change_notification(self, status):
        print(json.dumps({"t": time.time(), "subscription_status": str(status)}), flush=True)


async def cmd_watch(args):
    async with MachineSession(args) as (client, ns, machine):
        sub = await client.create_subscription(100, Printer())
        await sub.subscribe_data_change(
            [client.get_node(f"ns={ns};s=Machine.{n}") for n in ["Online", "State", *(args.node or [])]]
        )
        # A queue of its own: the server may raise several events in one update (a fault and a
        # chatter start), and async-opcua gives a queue size of 0 (asyncua's default) just 1.
        await sub.subscribe_events(machine, queuesize=EVENT_QUEUE)
        print(json.dumps({"t": time.time(), "subscribed": True}), flush=True)
        await asyncio.sleep(args.seconds)


async def cmd_endpoints(args):
    client = Client(args.url, timeout=10)
    endpoints = await client.connect_and_get_server_endpoints()
    print(json.dumps([
        {
            "url": e.EndpointUrl,
            "policy": e.SecurityPolicyUri.rsplit("#", 1)[-1],
            "mode": e.SecurityMode.name,
            "tokens": [t.TokenType.name for t in e.UserIdentityTokens],
            "has_certificate": bool(e.ServerCertificate),
        }
        for e in endpoints
    ]))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("cert")
    c.add_argument("--dir", required=True)
    for name in ("read", "call", "watch"):
        s = sub.add_parser(name)
        s.add_argument("--url", required=True)
        s.add_argument("--dir", required=True)
        s.add_argument("--user")
        s.add_argument("--password")
        if name == "call":
            s.add_argument("method")
            s.add_argument("--double", type=float, action="append", help="an input argument (Double)")
        if name == "watch":
            s.add_argument("--seconds", type=float, default=10.0)
            s.add_argument("--node", action="append", help="also watch Machine.NODE")
    e = sub.add_parser("endpoints")
    e.add_argument("--url", required=True)
    args = p.parse_args()
    command = {
        "cert": cmd_cert,
        "read": cmd_read,
        "call": cmd_call,
        "watch": cmd_watch,
        "endpoints": cmd_endpoints,
    }[args.command]
    try:
        asyncio.run(command(args))
    except Exception as e:  # noqa: BLE001 - the test reads the message
        print(json.dumps({"error": f"{type(e).__name__}: {e}"}))
        sys.exit(1)


if __name__ == "__main__":
    main()

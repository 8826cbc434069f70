"""Tokens on every call, refusals as MotionCostError, and TLS with a CA
file."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

import motioncost
import motioncost.aio

ONE = (np.zeros((1, 3)), np.array([[3.0, 0.0]]))


def test_calls_without_a_good_token_are_refused(auth_server):
    server, _ = auth_server
    for token in (None, "mct_not-a-token"):
        with motioncost.Client(server.addr, token=token) as client:
            with pytest.raises(motioncost.MotionCostError) as e:
                client.path_cost("soldier:run", *ONE)
            assert e.value.code.name == "UNAUTHENTICATED", e.value
            if token is None:
                assert "read" in e.value.message, "the refusal names the role the method needs"
            with pytest.raises(motioncost.MotionCostError) as e:
                with client.path_cost_stream("soldier:run") as pc:
                    pc(*ONE)
            assert e.value.code.name == "UNAUTHENTICATED"


def test_a_token_goes_on_every_call(auth_server):
    server, tokens = auth_server
    with motioncost.Client(server.addr, token=tokens.read) as client:
        seconds = client.path_cost("soldier:run", *ONE)
        assert 0 < seconds[0] < 3
        with client.path_cost_stream("soldier:run") as pc:
            for _ in range(3):
                np.testing.assert_array_equal(pc(*ONE), seconds)
        assert client.cost_map("soldier:run").seconds.shape == (10, 10)
        assert client.select("soldier", (0, 0, 0), (3, 0), ["run"]).best == "run"
        # Reading is not writing.
        with pytest.raises(motioncost.MotionCostError) as e:
            client.put_class("py-auth", ["some-clip"])
        assert e.value.code.name == "PERMISSION_DENIED" and "write" in e.value.message
    with motioncost.Client(server.addr, token=tokens.write) as client:
        with pytest.raises(motioncost.MotionCostError) as e:
            client.put_class("py-auth", ["some-clip"])
        assert e.value.code.name != "PERMISSION_DENIED", "a write token may define classes"

    async def main():
        async with motioncost.aio.Client(server.addr, token=tokens.read) as client:
            got = await client.path_cost("soldier:run", *ONE)
        async with motioncost.aio.Client(server.addr) as anonymous:
            with pytest.raises(motioncost.MotionCostError) as e:
                await anonymous.path_cost("soldier:run", *ONE)
        return got, e.value

    got, error = asyncio.run(main())
    np.testing.assert_array_equal(got, seconds)
    assert error.code.name == "UNAUTHENTICATED", error


def test_asyncio_refusals_keep_their_code(auth_server):
    """grpc.aio turns a write that meets a just-ended call into INTERNAL
    (grpc/grpc#36066); the client writes only once the call is open, so
    every refusal arrives as what the server said."""
    server, _ = auth_server

    async def main():
        codes = []
        async with motioncost.aio.Client(server.addr) as client:
            for _ in range(40):
                for call in (
                    lambda: client.path_cost("soldier:run", *ONE),
                    lambda: client.reach_first(("soldier:run", (0, 0, 0)), [("soldier:walk", (3, 0, 0))]),
                ):
                    try:
                        await call()
                    except motioncost.MotionCostError as e:
                        codes.append(e.code.name)
                try:
                    async with client.path_cost_stream("soldier:run") as pc:
                        await pc(*ONE)
                except motioncost.MotionCostError as e:
                    codes.append(e.code.name)
        return codes

    codes = asyncio.run(main())
    assert codes == ["UNAUTHENTICATED"] * 120, sorted(set(codes))


def test_tls_with_a_ca_file(tls_server):
    server, ca = tls_server
    port = server.addr.rsplit(":", 1)[1]
    with motioncost.Client(f"localhost:{port}", tls_ca=ca, timeout_s=10) as client:
        assert 0 < client.path_cost("soldier:run", *ONE)[0] < 3
    with motioncost.Client(f"https://localhost:{port}", tls_ca=ca, timeout_s=10) as client:
        assert 0 < client.path_cost("soldier:run", *ONE)[0] < 3
    # Plaintext to a TLS port gets no answer.
    with motioncost.Client(f"localhost:{port}", timeout_s=5) as client:
        with pytest.raises(motioncost.MotionCostError) as e:
            client.path_cost("soldier:run", *ONE)
        assert e.value.code.name == "UNAVAILABLE"

"""The LCM URL check of the C nodes (common/pea_cli.c, pea_cli_check_lcm_url), for the
Python tools: a bad URL is one clear line, not a RuntimeError from lcm.LCM() followed
by a multicast-route hint that does not apply."""
import argparse
import ipaddress
import re


def problem(url):
    """None when url is one a node can open, else why not (udpm: an IPv4 multicast
    address, port 1..65535, ttl 0..255; other providers are left to LCM)."""
    if not url.startswith("udpm://"):
        return None if "://" in url else "no provider:// (e.g. udpm://239.255.76.67:7667)"
    network, _, options = url[len("udpm://"):].partition("?")
    addr, colon, port = network.partition(":")
    if addr:
        try:
            ip = ipaddress.IPv4Address(addr)
        except ValueError:
            return f"'{addr}' is not an IPv4 address"
        if not ip.is_multicast:
            return f"{addr} is not a multicast address (224.0.0.0 to 239.255.255.255)"
    if colon and not (port.isdigit() and 1 <= int(port) <= 65535):
        return f"port '{port}' is not in 1..65535"
    ttl = re.search(r"(?:^|&)ttl=([^&]*)", options)
    if ttl and not (ttl.group(1).isdigit() and int(ttl.group(1)) <= 255):
        return "ttl must be 0..255"
    return None


def argument(url):
    """argparse type= for --lcm-url."""
    why = problem(url)
    if why:
        raise argparse.ArgumentTypeError(f"bad LCM URL '{url}': {why}")
    return url


DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"  # liblcm's own default


def with_receive_buffer(url, size_bytes=4 << 20):
    """url (None: LCM_DEFAULT_URL, else LCM's default) asking the kernel for a socket
    receive buffer of size_bytes (udpm's recv_buf_size; the kernel caps it at
    net.core.rmem_max, which ./hil doctor checks): room for a stall of a Python reader
    at 10 kHz. A URL that sets recv_buf_size, or is not udpm, is left as it is."""
    import os
    url = url or os.environ.get("LCM_DEFAULT_URL") or DEFAULT_URL
    if not url.startswith("udpm://") or "recv_buf_size=" in url:
        return url
    return url + ("&" if "?" in url else "?") + f"recv_buf_size={size_bytes}"

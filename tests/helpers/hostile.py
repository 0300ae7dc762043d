"""Request lines that broke the control socket once (issue 14): each must get a reply or a close.

Lone surrogates (no reply could carry them), a 5,000-digit integer (over Python's int-string
limit), nesting past the recursion limit, JSON's non-numbers, scalar params, a float id,
bytes that are not UTF-8.
"""

HOSTILE = [
    b'{"jsonrpc":"2.0","id":"\\ud800","method":"status"}',
    b'{"jsonrpc":"2.0","id":1,"method":"\\ud800"}',
    b'{"jsonrpc":"2.0","id":"\\udfff","method":"estop"}',
    b'{"jsonrpc":"2.0","id":' + b"9" * 5000 + b',"method":"status"}',
    b'{"jsonrpc":"2.0","id":1,"method":"status","params":{"x":' + b"[" * 20000 + b"]" * 20000
    + b"}}",
    b"[" * 30000,
    b'{"jsonrpc":"2.0","id":NaN,"method":"status"}',
    b'{"jsonrpc":"2.0","id":1,"method":"status","params":{"x":Infinity}}',
    b'{"jsonrpc":"2.0","id":1,"method":"status","params":{"x":1e999}}',
    b'{"jsonrpc":"2.0","id":1,"method":"status","params":7}',
    b'{"jsonrpc":"2.0","id":1.5,"method":"status"}',
    b"\xff\xfe\x00garbage",
]

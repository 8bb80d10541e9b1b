"""Schemathesis hooks for scripts/schemathesis (loaded through SCHEMATHESIS_HOOKS).

The dataset upload's multipart `manifest` part may be sent as text/plain, application/toml or
application/json (openapi.yaml). Schemathesis has no serializer for application/toml, so a
stateful scenario that picked it errored before sending ("Serialization not possible"); the
manifest is text either way, and goes on the wire as text.
"""

import schemathesis

schemathesis.serializer.alias("application/toml", "text/plain")

# clients/cpp (client library + CLI for VR integrations) and clients/web (npm, built by
# scripts/setup) arrive with the clients issue; they use only the public HTTP/WS API.

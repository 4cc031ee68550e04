# A whole lab on one machine: the zenoh router, two twin rigs and the
# gateway, each in its own container, every zenoh link mutual TLS through the
# router with its access control (docs/DEPLOY.md walks the same lab through
# two hosts). From the repository's root:
#
#   fingerlab-server lab-certs --out deploy/certs --rig finger1 --rig finger2 \
#       --client ada --client gateway --viewer guest --san localhost --san gateway=localhost
#   sudo chown 10001:10001 deploy/certs/*.key     # rootless podman: podman unshare chown 10001:10001 deploy/certs/*.key
#   docker compose -f deploy/compose.yaml up --build      # or podman compose
#
# then, from the same machine (ada's identity, the router's published port):
#   fingerlab rigs --connect tls/localhost:7447 --tls-ca deploy/certs/ca.pem \
#       --tls-cert deploy/certs/ada.pem --tls-key deploy/certs/ada.key
# and the gateway at https://localhost:8443/ (its certificate is of the lab
# CA: curl --cacert deploy/certs/ca.pem).
#
# The router's configuration is the committed deploy/zenoh/router.json5 (its
# access control names finger1, finger2, finger3, ada, gateway, guest and the
# routers router and site2; certificates in /etc/fingerlab/certs). Each
# container gets the CA and its own certificate and key only, never ca.key.
# The rigs' token hash is a placeholder no token matches: put yours
# (fingerlab-server hash-token) in deploy/finger1.toml and finger2.toml.
#
# Not run where it was written (no container engine runs there);
# tests/tests/e2e/deploy_files.rs checks it statically: it parses, every file it
# mounts exists (or is one the lab-certs command above writes), each process
# is given every file its configuration names, and only 7447 and 8443 are
# published.

name: fingerlab

x-hardening: &hardening
  init: true
  restart: unless-stopped
  read_only: true
  tmpfs: ["/tmp"]
  cap_drop: ["ALL"]
  security_opt: ["no-new-privileges:true"]

services:
  router:
    <<: *hardening
    build:
      context: ..
      dockerfile: deploy/Containerfile
      target: zenohd
    image: localhost/fingerlab-zenohd:1.10.2
    command: ["-c", "/etc/fingerlab/zenoh/router.json5"]
    volumes:
      - ./zenoh/router.json5:/etc/fingerlab/zenoh/router.json5:ro
      - ./certs/ca.pem:/etc/fingerlab/certs/ca.pem:ro
      - ./certs/router.pem:/etc/fingerlab/certs/router.pem:ro
      - ./certs/router.key:/etc/fingerlab/certs/router.key:ro
    ports:
      # zenoh over TLS, for a CLI on this machine; drop 127.0.0.1: to open
      # it to the lab (a workstation, a second site's router)
      - "127.0.0.1:7447:7447"
    healthcheck:
      # the listener is up (a TCP connect, no TLS handshake)
      test: ["CMD", "bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/7447"]
      interval: 30s
      timeout: 3s
      start_period: 20s
      start_interval: 1s

  finger1:
    <<: *hardening
    build:
      context: ..
      dockerfile: deploy/Containerfile
    image: localhost/fingerlab:latest
    command: ["fingerlab-server", "--config", "/etc/fingerlab/rig.toml"]
    stop_grace_period: 10s
    depends_on:
      router:
        condition: service_healthy
    volumes:
      - ./finger1.toml:/etc/fingerlab/rig.toml:ro
      - ./certs/ca.pem:/etc/fingerlab/certs/ca.pem:ro
      - ./certs/finger1.pem:/etc/fingerlab/certs/finger1.pem:ro
      - ./certs/finger1.key:/etc/fingerlab/certs/finger1.key:ro
      - finger1-data:/var/lib/fingerlab

  finger2:
    <<: *hardening
    image: localhost/fingerlab:latest
    command: ["fingerlab-server", "--config", "/etc/fingerlab/rig.toml"]
    stop_grace_period: 10s
    depends_on:
      router:
        condition: service_healthy
      finger1:
        condition: service_started   # finger1 builds the image
    volumes:
      - ./finger2.toml:/etc/fingerlab/rig.toml:ro
      - ./certs/ca.pem:/etc/fingerlab/certs/ca.pem:ro
      - ./certs/finger2.pem:/etc/fingerlab/certs/finger2.pem:ro
      - ./certs/finger2.key:/etc/fingerlab/certs/finger2.key:ro
      - finger2-data:/var/lib/fingerlab

  gateway:
    <<: *hardening
    image: localhost/fingerlab:latest
    command: ["fingerlab-server", "gateway", "--config", "/etc/fingerlab/gateway.toml"]
    depends_on:
      router:
        condition: service_healthy
      finger1:
        condition: service_started
    volumes:
      - ./gateway.toml:/etc/fingerlab/gateway.toml:ro
      - ./certs/ca.pem:/etc/fingerlab/certs/ca.pem:ro
      - ./certs/gateway.pem:/etc/fingerlab/certs/gateway.pem:ro
      - ./certs/gateway.key:/etc/fingerlab/certs/gateway.key:ro
    ports:
      # the lab's one HTTPS entry point; drop 127.0.0.1: to open it
      - "127.0.0.1:8443:8443"
    healthcheck:
      test: ["CMD", "bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8443"]
      interval: 30s
      timeout: 3s
      start_period: 20s
      start_interval: 1s

volumes:
  finger1-data:
  finger2-data:

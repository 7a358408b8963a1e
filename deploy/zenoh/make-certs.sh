#!/usr/bin/env bash
# Makes the TLS files of a rig's zenoh router with openssl:
#   ca.pem, ca-key.pem            a certificate authority of the rig's own
#   router.pem, router-key.pem    the router's certificate, valid for every
#                                 name and address given (clients check it)
#   <name>.pem, <name>-key.pem    with --client NAME: a client certificate
#                                 (CN = NAME), for mutual TLS
# An existing CA in the folder is kept, so certificates made later (a new
# client, a renewed router) are signed by the same CA the clients trust.
#
# usage: deploy/zenoh/make-certs.sh [-o DIR] [-d DAYS] [--client NAME]... NAME_OR_IP...
#   -o DIR    where to write (default /etc/paul/zenoh/certs)
#   -d DAYS   how long the new certificates are valid (default 825)
#   NAME_OR_IP  the router's host names and IP addresses, as clients reach it
#               (e.g. rig-pc rig-pc.lab 192.0.2.10)
# Copy ca.pem to every machine of the rig; router-key.pem stays on the router's
# machine, readable by the router's user only (chmod 600, chown zenohd).
set -euo pipefail

out=/etc/paul/zenoh/certs
days=825
clients=()
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    -o) out="$2"; shift 2 ;;
    -d) days="$2"; shift 2 ;;
    --client) clients+=("$2"); shift 2 ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    -*) echo "make-certs: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) names+=("$1"); shift ;;
  esac
done
if [ ${#names[@]} -eq 0 ]; then
  echo "make-certs: name the router's host names or addresses, e.g. rig-pc 192.0.2.10 (see --help)" >&2
  exit 2
fi

mkdir -p "$out"
umask 077
cd "$out"

if [ ! -f ca.pem ] || [ ! -f ca-key.pem ]; then
  openssl req -x509 -newkey rsa:2048 -nodes -sha256 -days 3650 \
    -keyout ca-key.pem -out ca.pem -subj "/CN=PAUL rig CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
  echo "make-certs: new CA $out/ca.pem"
fi

san=""
for n in "${names[@]}"; do
  if [[ "$n" =~ ^[0-9.]+$ || "$n" == *:* ]]; then san+="IP:$n,"; else san+="DNS:$n,"; fi
done
san="${san%,}"

sign() { # name cn ext
  local name="$1" cn="$2" ext="$3"
  openssl req -newkey rsa:2048 -nodes -sha256 -keyout "$name-key.pem" -out "$name.csr" -subj "/CN=$cn" 2>/dev/null
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial \
    -days "$days" -sha256 -out "$name.pem" -extfile <(printf '%s\n' "$ext") 2>/dev/null
  rm -f "$name.csr"
  echo "make-certs: $out/$name.pem (CN=$cn, $days days)"
}

sign router "${names[0]}" "subjectAltName=$san
basicConstraints=CA:FALSE
extendedKeyUsage=serverAuth"
for c in "${clients[@]}"; do
  sign "$c" "$c" "basicConstraints=CA:FALSE
extendedKeyUsage=clientAuth"
done
chmod 644 ca.pem router.pem

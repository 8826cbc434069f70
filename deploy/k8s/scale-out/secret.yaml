# The PostgreSQL store's URL, read by every pod as MOTIONCOST_STORE
# (deployment.yaml). The value below is a PLACEHOLDER: no such host or
# password exists, and pods started with it reach no database and never
# become ready. Put your own URL here, or create the Secret from the
# command line instead of applying this file:
#
#   kubectl create secret generic motioncost-store \
#     --from-literal=url='postgres://USER:PASSWORD@HOST:5432/DATABASE?sslmode=require'
#
# - postgres:// or postgresql://, any database USER may create tables in:
#   every pod runs the schema migrations at start (under an advisory lock,
#   so pods may start together).
# - A password with characters such as @ : / ? # % must be percent-encoded.
# - sslmode=require: TLS only, and the server's certificate must chain to
#   the image's CA certificates (Debian's ca-certificates) and name HOST;
#   for a private CA, mount its PEM file and pass `--store-ca FILE`.
#   Without sslmode (prefer), TLS is used when the server offers it but
#   its certificate is not checked; sslmode=disable is plaintext. Outside
#   a network you trust end to end, keep sslmode=require.
apiVersion: v1
kind: Secret
metadata:
  name: motioncost-store
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
type: Opaque
stringData:
  url: postgres://motioncost:PLACEHOLDER-CHANGE-ME@postgres.example.invalid:5432/motioncost?sslmode=require

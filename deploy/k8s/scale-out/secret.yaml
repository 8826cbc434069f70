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
# - sslmode: outside a network you trust end to end, reach PostgreSQL over
#   TLS; sslmode=require refuses a connection without it.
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

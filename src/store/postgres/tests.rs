//! PostgreSQL's own tests, on fresh databases of the server that
//! `MOTIONCOST_TEST_POSTGRES` names (each skipped when it is unset):
//! migrations, chunking, leases, races between replicas, and failing fast
//! without a server, TLS by `sslmode` (when `MOTIONCOST_TEST_POSTGRES_CA`
//! names the CA of a server that speaks it). The [`Store`] contract is
//! tested in `store/tests.rs`.

use std::net::TcpListener;
use std::path::PathBuf;
use std::sync::Barrier;
use std::thread;
use std::time::{Duration, Instant};

use super::chunks::CHUNK_BYTES;
use super::migrate::MIGRATIONS;
use super::*;
use crate::store::tests::{amc, class, clip, noise};

/// A fresh database's URL and a store on it.
fn fresh() -> Option<(String, PgStore)> {
    let url = testing::fresh_database()?;
    let store = PgStore::connect(&url, 4).unwrap();
    Some((url, store))
}

fn versions(store: &PgStore) -> Vec<(i32, String)> {
    let rows = store.sql("SELECT version, name FROM schema_migrations ORDER BY version", &[]);
    rows.iter().map(|r| (r.get(0), r.get(1))).collect()
}

fn count(store: &PgStore, sql: &str) -> i64 {
    store.sql(sql, &[])[0].get(0)
}

#[test]
fn migrations_run_once_however_many_connect() {
    let Some(url) = testing::fresh_database() else { return };
    let barrier = Barrier::new(4);
    thread::scope(|s| {
        let connects: Vec<_> = (0..4)
            .map(|_| {
                s.spawn(|| {
                    barrier.wait();
                    PgStore::connect(&url, 1)
                })
            })
            .collect();
        for connect in connects {
            connect.join().unwrap().unwrap();
        }
    });
    let store = PgStore::connect(&url, 1).unwrap(); // and once more, after
    let expected: Vec<_> = MIGRATIONS.iter().map(|m| (m.version, m.name.to_owned())).collect();
    assert_eq!(versions(&store), expected);
    let tables = "SELECT count(*) FROM pg_tables WHERE schemaname = 'public'";
    assert_eq!(count(&store, tables), TABLES.len() as i64);
    assert!(store.put_clip(&clip("a"), b"a").unwrap());
}

#[test]
fn a_newer_schema_is_refused() {
    let Some((url, store)) = fresh() else { return };
    store.sql("INSERT INTO schema_migrations (version, name) VALUES (9999, 'future')", &[]);
    let err = PgStore::connect(&url, 1).err().expect("a newer schema must be refused");
    let message = err.to_string();
    assert!(message.contains("version 9999, newer than this motioncost knows"), "{message}");
}

#[test]
fn values_larger_than_a_chunk_round_trip() {
    let Some((_url, store)) = fresh() else { return };
    let key = Digest::of(b"big map");
    let big = noise(20 << 20, 7);
    store.put_map(&key, &big).unwrap();
    assert!(store.map(&key).unwrap() == Some(big.clone()), "20 MiB map differs");
    assert_eq!(count(&store, "SELECT count(*) FROM map_chunks"), 3);
    // Replacing with a smaller value leaves none of the old chunks.
    let smaller = noise(CHUNK_BYTES + 1, 8);
    store.put_map(&key, &smaller).unwrap();
    assert!(store.map(&key).unwrap() == Some(smaller), "replaced map differs");
    assert_eq!(count(&store, "SELECT count(*) FROM map_chunks"), 2);
    store.put_map(&key, b"").unwrap();
    assert_eq!(store.map(&key).unwrap(), Some(vec![]));

    let bytes = noise(2 * CHUNK_BYTES, 9);
    assert!(store.put_clip(&clip("c"), &bytes).unwrap());
    assert!(store.clip_bytes("c").unwrap() == Some(bytes), "clip bytes differ");
    let graph = GraphRecord {
        class: "w".into(),
        version: 3,
        graph: noise(9 << 20, 10),
        report: vec![1],
        reader_version: 2,
    };
    store.put_graph(&graph).unwrap();
    assert!(store.graph("w", 3).unwrap() == Some(graph), "graph differs");
    // Deleting a clip deletes its chunks.
    store.delete_clip("c").unwrap();
    assert_eq!(count(&store, "SELECT count(*) FROM clip_chunks"), 0);
}

#[test]
fn a_missing_chunk_is_corrupt() {
    let Some((_url, store)) = fresh() else { return };
    let key = Digest::of(b"map");
    store.put_map(&key, &noise(3 * CHUNK_BYTES, 1)).unwrap();
    store.sql("DELETE FROM map_chunks WHERE n = 1", &[]);
    let err = store.map(&key).unwrap_err();
    assert!(matches!(&err, StoreError::Corrupt { table: "map_chunks", .. }), "{err}");
    assert!(err.to_string().contains("chunk 1 of 3 missing"), "{err}");
    store.sql("DELETE FROM map_chunks WHERE n = 2", &[]);
    assert!(matches!(store.map(&key), Err(StoreError::Corrupt { .. })));
}

#[test]
fn leases_by_the_database_clock() {
    let Some((_url, store)) = fresh() else { return };
    let leases = store.leases().unwrap();
    let long = Duration::from_secs(60);
    assert!(leases.claim("build walker", "a", long).unwrap());
    assert!(leases.claim("build walker", "a", long).unwrap(), "the holder renews");
    assert!(!leases.claim("build walker", "b", long).unwrap(), "another holder waits");
    assert!(leases.claim("build runner", "b", long).unwrap(), "other keys are free");
    leases.release("build walker", "b").unwrap(); // not b's: nothing happens
    assert!(!leases.claim("build walker", "b", long).unwrap());
    leases.release("build walker", "a").unwrap();
    assert!(leases.claim("build walker", "b", long).unwrap(), "released, then claimed");

    let short = Duration::from_millis(200);
    assert!(leases.claim("map", "a", short).unwrap());
    assert!(!leases.claim("map", "b", short).unwrap());
    thread::sleep(Duration::from_millis(300));
    assert!(leases.claim("map", "b", long).unwrap(), "a lapsed claim is taken over");
    assert!(!leases.claim("map", "a", short).unwrap());
}

#[test]
fn replicas_racing_on_one_new_class_get_distinct_versions() {
    let Some((url, first)) = fresh() else { return };
    let second = PgStore::connect(&url, 2).unwrap();
    first.put_clip(&clip("a"), b"a").unwrap();
    first.put_clip(&clip("b"), b"b").unwrap();
    for round in 0..20 {
        let name = format!("class{round}");
        let barrier = Barrier::new(2);
        let put = |store: &PgStore, clips: &[&str]| {
            barrier.wait();
            store.put_class(&class(&name, clips)).unwrap().version
        };
        let (x, y) = thread::scope(|s| {
            let x = s.spawn(|| put(&first, &["a"]));
            let y = s.spawn(|| put(&second, &["b"]));
            (x.join().unwrap(), y.join().unwrap())
        });
        assert_eq!((x.min(y), x.max(y)), (1, 2), "{name}");
    }
}

#[test]
fn replicas_racing_put_class_and_delete_clip_stay_consistent() {
    let Some((url, first)) = fresh() else { return };
    let second = PgStore::connect(&url, 2).unwrap();
    for round in 0..20 {
        let id = format!("clip{round}");
        first.put_clip(&clip(&id), b"x").unwrap();
        let barrier = Barrier::new(2);
        let (put, deleted) = thread::scope(|s| {
            let put = s.spawn(|| {
                barrier.wait();
                first.put_class(&class(&format!("class{round}"), &[id.as_str()]))
            });
            let delete = s.spawn(|| {
                barrier.wait();
                second.delete_clip(&id)
            });
            (put.join().unwrap(), delete.join().unwrap())
        });
        match (put, deleted) {
            (Ok(_), Err(StoreError::InUse { .. })) => assert!(first.clip(&id).unwrap().is_some()),
            (Err(StoreError::UnknownClip { .. }), Ok(())) => {}
            other => panic!("round {round}: {other:?}"),
        }
    }
}

#[test]
fn replicas_racing_on_one_upload_store_it_once() {
    let Some((url, first)) = fresh() else { return };
    let second = PgStore::connect(&url, 2).unwrap();
    first.put_clip(&clip("asf"), b"asf").unwrap();
    for round in 0..10 {
        let id = format!("m{round}");
        let barrier = Barrier::new(2);
        let upload = |store: &PgStore| {
            barrier.wait();
            store.put_clip(&amc(&id, "asf"), b"amc").unwrap()
        };
        let stored = thread::scope(|s| {
            let x = s.spawn(|| upload(&first));
            let y = s.spawn(|| upload(&second));
            [x.join().unwrap(), y.join().unwrap()]
        });
        assert_eq!(stored.iter().filter(|s| **s).count(), 1, "round {round}: {stored:?}");
    }
}

#[test]
fn an_unreachable_server_fails_fast() {
    // A closed port: refused at once.
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("postgres://motioncost:secret@127.0.0.1:{port}/db");
    let started = Instant::now();
    let err = PgStore::connect(&url, 1).err().expect("nothing listens there");
    assert!(started.elapsed() < TIMEOUT, "{:?}", started.elapsed());
    assert!(matches!(err, StoreError::Unavailable(_)), "worth a retry: {err:?}");
    let message = err.to_string();
    let redacted = format!("postgres://motioncost:***@127.0.0.1:{port}/db");
    assert!(message.contains(&redacted) && !message.contains("secret"), "{message}");

    // A server that accepts and never answers: the timeout ends the wait.
    let silent = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("postgres://u@{}/db", silent.local_addr().unwrap());
    let started = Instant::now();
    let err = PgStore::connect_with(&url, 1, None, Duration::from_millis(500)).err().unwrap();
    let elapsed = started.elapsed();
    assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    assert!(err.to_string().contains("timed out after 0.5 s"), "{err}");
}

#[test]
fn connections_the_server_dropped_are_unavailable_then_replaced() {
    let Some((url, store)) = fresh() else { return };
    store.put_clip(&clip("a"), b"abc").unwrap();
    let name = url.rsplit('/').next().unwrap().to_string();
    let admin = std::env::var(testing::ENV).unwrap();
    let killer = PgStore::connect(&admin, 1).unwrap();
    let killed = killer.sql(
        "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity WHERE datname = $1",
        &[&name],
    );
    assert!(killed[0].get::<_, i64>(0) >= 1, "the store had a connection");
    // The dropped connection fails its next use as worth a retry; the pool
    // then opens a new one.
    let mut outcomes = Vec::new();
    for _ in 0..3 {
        outcomes.push(store.clip("a"));
    }
    for outcome in &outcomes {
        match outcome {
            Ok(found) => assert_eq!(found.as_ref().map(|c| c.id.as_str()), Some("a")),
            Err(e) => assert!(matches!(e, StoreError::Unavailable(_)), "{e:?}"),
        }
    }
    assert!(outcomes.last().unwrap().is_ok(), "reconnected: {outcomes:?}");
}

#[test]
fn bad_urls_are_clear_errors() {
    for url in ["postgres://u@h:notaport/db", "nonsense=1"] {
        let err = PgStore::connect(url, 1).err().expect("a bad URL");
        assert!(err.to_string().contains("invalid PostgreSQL URL"), "{url}: {err}");
    }
}

#[test]
fn redact_hides_passwords() {
    let cases = [
        ("postgres://u:pw@h:5432/db", "postgres://u:***@h:5432/db"),
        ("postgres://u@h/db", "postgres://u@h/db"),
        (
            "postgres://u:p@ss@h/db?password=x&sslmode=disable",
            "postgres://u:***@h/db?password=***&sslmode=disable",
        ),
        ("host=h password=pw user=u", "host=h password=*** user=u"),
    ];
    for (url, expected) in cases {
        assert_eq!(PgStore::redact(url), expected);
    }
}

#[test]
fn dropping_inside_a_runtime_neither_blocks_nor_panics() {
    let Some((_url, store)) = fresh() else { return };
    let runtime = tokio::runtime::Builder::new_current_thread().build().unwrap();
    runtime.block_on(async move { drop(store) });
}

/// A fresh database's URL with `sslmode`, and the CA of the server's
/// certificate; `None` (skipped) unless the test server speaks TLS.
fn fresh_tls(sslmode: &str) -> Option<(String, PathBuf)> {
    let ca = std::env::var_os(testing::CA_ENV).filter(|ca| !ca.is_empty());
    let Some(ca) = ca else {
        eprintln!("skipped: set {}", testing::CA_ENV);
        return None;
    };
    let url = testing::fresh_database()?;
    Some((testing::with_param(&url, "sslmode", sslmode), PathBuf::from(ca)))
}

/// Whether the store's connection is TLS, as the server sees it.
fn is_tls(store: &PgStore) -> bool {
    store.sql("SELECT ssl FROM pg_stat_ssl WHERE pid = pg_backend_pid()", &[])[0].get(0)
}

#[test]
fn require_with_the_ca_is_tls_and_works() {
    let Some((url, ca)) = fresh_tls("require") else { return };
    let store = PgStore::connect_with_ca(&url, 2, Some(&ca)).unwrap();
    assert!(is_tls(&store), "sslmode=require must be TLS");
    assert!(store.put_clip(&clip("a"), b"over tls").unwrap());
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").unwrap().as_deref(), Some(&b"over tls"[..]));

    // The certificate must also name the host: reach the same server as
    // a name it was not issued for.
    if let Some(wrong) = url.contains("@127.0.0.1:").then(|| {
        let url = url.replacen("@127.0.0.1:", "@wrong.invalid:", 1);
        testing::with_param(&url, "hostaddr", "127.0.0.1")
    }) {
        let err = PgStore::connect_with_ca(&wrong, 1, Some(&ca)).err().expect("a wrong name");
        let message = err.to_string();
        assert!(message.contains("not valid for name"), "{message}");
    }
}

#[test]
fn require_without_the_ca_fails_fast_on_the_certificate() {
    let Some((url, _ca)) = fresh_tls("require") else { return };
    let url = url.replacen("postgres@", "postgres:secret@", 1);
    let started = Instant::now();
    let err = PgStore::connect(&url, 1).err().expect("a certificate from an unknown CA");
    let elapsed = started.elapsed();
    assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    assert!(matches!(err, StoreError::Database(_)), "{err:?}");
    let message = err.to_string();
    assert!(message.contains("invalid peer certificate: UnknownIssuer"), "{message}");
    assert!(message.contains(&PgStore::redact(&url)) && !message.contains("secret"), "{message}");
}

#[test]
fn disable_is_plaintext_and_prefer_is_unchecked_tls() {
    let Some((url, _ca)) = fresh_tls("disable") else { return };
    let store = PgStore::connect(&url, 1).unwrap();
    assert!(!is_tls(&store), "sslmode=disable must be plaintext");
    assert!(store.put_clip(&clip("a"), b"plain").unwrap());
    // The default, prefer, takes the TLS the server offers, with a
    // certificate no root of the system's vouches for, as libpq does.
    let prefer = url.replacen("sslmode=disable", "sslmode=prefer", 1);
    let store = PgStore::connect(&prefer, 1).unwrap();
    assert!(is_tls(&store), "sslmode=prefer must take the server's TLS");
    assert_eq!(store.clip("a").unwrap(), Some(clip("a")));
}

#[test]
fn bad_ca_files_are_clear_errors() {
    // Each is refused before connecting: no server needed.
    let url = "postgres://u@127.0.0.1:1/db?sslmode=require";
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.pem");
    let empty = dir.path().join("empty.pem");
    std::fs::write(&empty, "not a certificate\n").unwrap();
    let garbage = dir.path().join("garbage.pem");
    std::fs::write(&garbage, "-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n")
        .unwrap();
    for (ca, why) in [(&missing, "No such file"), (&empty, "no PEM"), (&garbage, "certificate 1")] {
        let err = PgStore::connect_with_ca(url, 1, Some(ca)).err().expect("a bad CA file");
        let message = err.to_string();
        let named = format!("PostgreSQL CA file {}", ca.display());
        assert!(message.contains(&named) && message.contains(why), "{message}");
    }
    // A CA file is only of use with sslmode=require.
    for url in ["postgres://u@127.0.0.1:1/db", "postgres://u@127.0.0.1:1/db?sslmode=disable"] {
        let err = PgStore::connect_with_ca(url, 1, Some(&empty)).err().expect("no require");
        assert!(err.to_string().contains("checked only with sslmode=require"), "{url}: {err}");
    }
}

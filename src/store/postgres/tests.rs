//! PostgreSQL's own tests, on fresh databases of the server that
//! `MOTIONCOST_TEST_POSTGRES` names (each ignored when it is unset):
//! migrations, chunking, leases, races between replicas, and failing fast
//! without a server, TLS by `sslmode` (when `MOTIONCOST_TEST_POSTGRES_CA`
//! names the CA of a server that speaks it). The [`Store`] contract is
//! tested in `store/tests.rs`.

use std::net::TcpListener;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use super::chunks::CHUNK_BYTES;
use super::migrate::MIGRATIONS;
use super::*;
use crate::digest::Digest;
use crate::store::GraphRecord;
use crate::store::tests::{amc, class, clip, noise};

/// A fresh database's URL and a store on it.
async fn fresh() -> (String, PgStore) {
    let url = testing::fresh_database();
    let store = PgStore::connect(&url, 4).await.unwrap();
    (url, store)
}

async fn versions(store: &PgStore) -> Vec<(i32, String)> {
    let rows = store.sql("SELECT version, name FROM schema_migrations ORDER BY version", &[]).await;
    rows.iter().map(|r| (r.get(0), r.get(1))).collect()
}

async fn count(store: &PgStore, sql: &str) -> i64 {
    store.sql(sql, &[]).await[0].get(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn migrations_run_once_however_many_connect() {
    let url = testing::fresh_database();
    // Four connects at once, each on a task of its own.
    let connects: Vec<_> = (0..4)
        .map(|_| {
            let url = url.clone();
            tokio::spawn(async move { PgStore::connect(&url, 1).await })
        })
        .collect();
    for connect in connects {
        connect.await.unwrap().unwrap();
    }
    let store = PgStore::connect(&url, 1).await.unwrap(); // and once more, after
    let expected: Vec<_> = MIGRATIONS.iter().map(|m| (m.version, m.name.to_owned())).collect();
    assert_eq!(versions(&store).await, expected);
    let tables = "SELECT count(*) FROM pg_tables WHERE schemaname = 'public'";
    assert_eq!(count(&store, tables).await, TABLES.len() as i64);
    assert!(store.put_clip(&clip("a"), b"a").await.unwrap());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn a_newer_schema_is_refused() {
    let (url, store) = fresh().await;
    store.sql("INSERT INTO schema_migrations (version, name) VALUES (9999, 'future')", &[]).await;
    let err = PgStore::connect(&url, 1).await.err().expect("a newer schema must be refused");
    let message = err.to_string();
    assert!(message.contains("version 9999, newer than this motioncost knows"), "{message}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn values_larger_than_a_chunk_round_trip() {
    let (_url, store) = fresh().await;
    let key = Digest::of(b"big map");
    let big = noise(20 << 20, 7);
    store.put_map(&key, &big).await.unwrap();
    assert!(store.map(&key).await.unwrap() == Some(big.clone()), "20 MiB map differs");
    assert_eq!(count(&store, "SELECT count(*) FROM map_chunks").await, 3);
    // Replacing with a smaller value leaves none of the old chunks.
    let smaller = noise(CHUNK_BYTES + 1, 8);
    store.put_map(&key, &smaller).await.unwrap();
    assert!(store.map(&key).await.unwrap() == Some(smaller), "replaced map differs");
    assert_eq!(count(&store, "SELECT count(*) FROM map_chunks").await, 2);
    store.put_map(&key, b"").await.unwrap();
    assert_eq!(store.map(&key).await.unwrap(), Some(vec![]));

    let bytes = noise(2 * CHUNK_BYTES, 9);
    assert!(store.put_clip(&clip("c"), &bytes).await.unwrap());
    assert!(store.clip_bytes("c").await.unwrap() == Some(bytes), "clip bytes differ");
    let graph = GraphRecord {
        class: "w".into(),
        version: 3,
        graph: noise(9 << 20, 10),
        report: Default::default(),
        reader_version: 2,
    };
    store.put_graph(&graph).await.unwrap();
    assert!(store.graph("w", 3).await.unwrap() == Some(graph), "graph differs");
    // Deleting a clip deletes its chunks.
    store.delete_clip("c").await.unwrap();
    assert_eq!(count(&store, "SELECT count(*) FROM clip_chunks").await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn a_missing_chunk_is_corrupt() {
    let (_url, store) = fresh().await;
    let key = Digest::of(b"map");
    store.put_map(&key, &noise(3 * CHUNK_BYTES, 1)).await.unwrap();
    store.sql("DELETE FROM map_chunks WHERE n = 1", &[]).await;
    let err = store.map(&key).await.unwrap_err();
    assert!(matches!(&err, StoreError::Corrupt { table: "map_chunks", .. }), "{err}");
    assert!(err.to_string().contains("chunk 1 of 3 missing"), "{err}");
    store.sql("DELETE FROM map_chunks WHERE n = 2", &[]).await;
    assert!(matches!(store.map(&key).await, Err(StoreError::Corrupt { .. })));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn leases_by_the_database_clock() {
    let (_url, store) = fresh().await;
    let leases = &store;
    let long = Duration::from_secs(60);
    assert!(leases.claim("build walker", "a", long).await.unwrap());
    assert!(leases.claim("build walker", "a", long).await.unwrap(), "the holder renews");
    assert!(!leases.claim("build walker", "b", long).await.unwrap(), "another holder waits");
    assert!(leases.claim("build runner", "b", long).await.unwrap(), "other keys are free");
    leases.release("build walker", "b").await.unwrap(); // not b's: nothing happens
    assert!(!leases.claim("build walker", "b", long).await.unwrap());
    leases.release("build walker", "a").await.unwrap();
    assert!(leases.claim("build walker", "b", long).await.unwrap(), "released, then claimed");

    let short = Duration::from_millis(200);
    assert!(leases.claim("map", "a", short).await.unwrap());
    assert!(!leases.claim("map", "b", short).await.unwrap());
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(leases.claim("map", "b", long).await.unwrap(), "a lapsed claim is taken over");
    assert!(!leases.claim("map", "a", short).await.unwrap());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn replicas_racing_on_one_new_class_get_distinct_versions() {
    let (url, first) = fresh().await;
    let second = PgStore::connect(&url, 2).await.unwrap();
    first.put_clip(&clip("a"), b"a").await.unwrap();
    first.put_clip(&clip("b"), b"b").await.unwrap();
    for round in 0..20 {
        let name = format!("class{round}");
        let (a, b) = (class(&name, &["a"]), class(&name, &["b"]));
        let (x, y) = tokio::join!(first.put_class(&a), second.put_class(&b));
        let (x, y) = (x.unwrap().version, y.unwrap().version);
        assert_eq!((x.min(y), x.max(y)), (1, 2), "{name}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn replicas_racing_put_class_and_delete_clip_stay_consistent() {
    let (url, first) = fresh().await;
    let second = PgStore::connect(&url, 2).await.unwrap();
    for round in 0..20 {
        let id = format!("clip{round}");
        first.put_clip(&clip(&id), b"x").await.unwrap();
        let definition = class(&format!("class{round}"), &[id.as_str()]);
        let (put, deleted) = tokio::join!(first.put_class(&definition), second.delete_clip(&id));
        match (put, deleted) {
            (Ok(_), Err(StoreError::InUse { .. })) => {
                assert!(first.clip(&id).await.unwrap().is_some())
            }
            (Err(StoreError::UnknownClip { .. }), Ok(())) => {}
            other => panic!("round {round}: {other:?}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn replicas_racing_on_one_upload_store_it_once() {
    let (url, first) = fresh().await;
    let second = PgStore::connect(&url, 2).await.unwrap();
    first.put_clip(&clip("asf"), b"asf").await.unwrap();
    for round in 0..10 {
        let id = format!("m{round}");
        let clip = amc(&id, "asf");
        let (x, y) = tokio::join!(first.put_clip(&clip, b"amc"), second.put_clip(&clip, b"amc"));
        let stored = [x.unwrap(), y.unwrap()];
        assert_eq!(stored.iter().filter(|s| **s).count(), 1, "round {round}: {stored:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unreachable_server_fails_fast() {
    // A closed port: refused at once.
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("postgres://motioncost:secret@127.0.0.1:{port}/db");
    let started = Instant::now();
    let err = PgStore::connect(&url, 1).await.err().expect("nothing listens there");
    assert!(started.elapsed() < TIMEOUT, "{:?}", started.elapsed());
    assert!(matches!(err, StoreError::Unavailable(_)), "worth a retry: {err:?}");
    let message = err.to_string();
    let redacted = format!("postgres://motioncost:***@127.0.0.1:{port}/db");
    assert!(message.contains(&redacted) && !message.contains("secret"), "{message}");

    // A server that accepts and never answers: the timeout ends the wait.
    let silent = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("postgres://u@{}/db", silent.local_addr().unwrap());
    let started = Instant::now();
    let err = PgStore::connect_with(&url, 1, None, Duration::from_millis(500)).await.err().unwrap();
    let elapsed = started.elapsed();
    assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    assert!(err.to_string().contains("timed out after 0.5 s"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn connections_the_server_dropped_are_unavailable_then_replaced() {
    let (url, store) = fresh().await;
    store.put_clip(&clip("a"), b"abc").await.unwrap();
    let name = url.rsplit('/').next().unwrap().to_string();
    let admin = std::env::var(testing::ENV).unwrap();
    let killer = PgStore::connect(&admin, 1).await.unwrap();
    let killed = killer
        .sql(
            "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity WHERE datname = $1",
            &[&name],
        )
        .await;
    assert!(killed[0].get::<_, i64>(0) >= 1, "the store had a connection");
    // The dropped connection fails its next use as worth a retry; the pool
    // then opens a new one.
    let mut outcomes = Vec::new();
    for _ in 0..3 {
        outcomes.push(store.clip("a").await);
    }
    for outcome in &outcomes {
        match outcome {
            Ok(found) => assert_eq!(found.as_ref().map(|c| c.id.as_str()), Some("a")),
            Err(e) => assert!(matches!(e, StoreError::Unavailable(_)), "{e:?}"),
        }
    }
    assert!(outcomes.last().unwrap().is_ok(), "reconnected: {outcomes:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_urls_are_clear_errors() {
    for url in ["postgres://u@h:notaport/db", "nonsense=1"] {
        let err = PgStore::connect(url, 1).await.err().expect("a bad URL");
        assert!(err.to_string().contains("invalid PostgreSQL URL"), "{url}: {err}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn redact_hides_passwords() {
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn dropping_inside_a_runtime_neither_blocks_nor_panics() {
    let (_url, store) = fresh().await;
    store.clip("a").await.unwrap();
    drop(store);
}

/// A fresh database's URL with `sslmode`, and the CA of the server's
/// certificate (the test server speaks TLS too: `.ci/postgres`).
fn fresh_tls(sslmode: &str) -> (String, PathBuf) {
    let ca = std::env::var_os(testing::CA_ENV).filter(|ca| !ca.is_empty());
    let Some(ca) = ca else {
        panic!("this test needs a PostgreSQL that speaks TLS: set {}", testing::CA_ENV);
    };
    let url = testing::fresh_database();
    (testing::with_param(&url, "sslmode", sslmode), PathBuf::from(ca))
}

/// Whether the store's connection is TLS, as the server sees it.
async fn is_tls(store: &PgStore) -> bool {
    store.sql("SELECT ssl FROM pg_stat_ssl WHERE pid = pg_backend_pid()", &[]).await[0].get(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn require_with_the_ca_is_tls_and_works() {
    let (url, ca) = fresh_tls("require");
    let store = PgStore::connect_with_ca(&url, 2, Some(&ca)).await.unwrap();
    assert!(is_tls(&store).await, "sslmode=require must be TLS");
    assert!(store.put_clip(&clip("a"), b"over tls").await.unwrap());
    assert_eq!(store.clip("a").await.unwrap(), Some(clip("a")));
    assert_eq!(store.clip_bytes("a").await.unwrap().as_deref(), Some(&b"over tls"[..]));

    // The certificate must also name the host: reach the same server as
    // a name it was not issued for.
    if let Some(wrong) = url.contains("@127.0.0.1:").then(|| {
        let url = url.replacen("@127.0.0.1:", "@wrong.invalid:", 1);
        testing::with_param(&url, "hostaddr", "127.0.0.1")
    }) {
        let err = PgStore::connect_with_ca(&wrong, 1, Some(&ca)).await.err().expect("a wrong name");
        let message = err.to_string();
        assert!(message.contains("not valid for name"), "{message}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn require_without_the_ca_fails_fast_on_the_certificate() {
    let (url, _ca) = fresh_tls("require");
    let url = url.replacen("postgres@", "postgres:secret@", 1);
    let started = Instant::now();
    let err = PgStore::connect(&url, 1).await.err().expect("a certificate from an unknown CA");
    let elapsed = started.elapsed();
    assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    assert!(matches!(err, StoreError::Database(_)), "{err:?}");
    let message = err.to_string();
    assert!(message.contains("invalid peer certificate: UnknownIssuer"), "{message}");
    assert!(message.contains(&PgStore::redact(&url)) && !message.contains("secret"), "{message}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(not(postgres_tests), ignore = "needs PostgreSQL: set MOTIONCOST_TEST_POSTGRES")]
async fn disable_is_plaintext_and_prefer_is_unchecked_tls() {
    let (url, _ca) = fresh_tls("disable");
    let store = PgStore::connect(&url, 1).await.unwrap();
    assert!(!is_tls(&store).await, "sslmode=disable must be plaintext");
    assert!(store.put_clip(&clip("a"), b"plain").await.unwrap());
    // The default, prefer, takes the TLS the server offers, with a
    // certificate no root of the system's vouches for, as libpq does.
    let prefer = url.replacen("sslmode=disable", "sslmode=prefer", 1);
    let store = PgStore::connect(&prefer, 1).await.unwrap();
    assert!(is_tls(&store).await, "sslmode=prefer must take the server's TLS");
    assert_eq!(store.clip("a").await.unwrap(), Some(clip("a")));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_ca_files_are_clear_errors() {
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
        let err = PgStore::connect_with_ca(url, 1, Some(ca)).await.err().expect("a bad CA file");
        let message = err.to_string();
        let named = format!("PostgreSQL CA file {}", ca.display());
        assert!(message.contains(&named) && message.contains(why), "{message}");
    }
    // A CA file is only of use with sslmode=require.
    for url in ["postgres://u@127.0.0.1:1/db", "postgres://u@127.0.0.1:1/db?sslmode=disable"] {
        let err = PgStore::connect_with_ca(url, 1, Some(&empty)).await.err().expect("no require");
        assert!(err.to_string().contains("checked only with sslmode=require"), "{url}: {err}");
    }
}

#[test]
fn params_join_the_query() {
    let cases = [
        ("postgres://u@h/d", "postgres://u@h/d?sslmode=require"),
        ("postgres://u@h/d?", "postgres://u@h/d?sslmode=require"),
        ("postgres://u@h/d?a=1", "postgres://u@h/d?a=1&sslmode=require"),
        ("postgres://u@h/d?a=1&", "postgres://u@h/d?a=1&sslmode=require"),
        ("host=h user=u", "host=h user=u sslmode=require"),
    ];
    for (url, expected) in cases {
        assert_eq!(testing::with_param(url, "sslmode", "require"), expected);
    }
}

#[test]
fn urls_name_the_new_database() {
    let cases = [
        ("postgres://postgres@127.0.0.1:5432/postgres", "postgres://postgres@127.0.0.1:5432/d"),
        ("postgres://u@h", "postgres://u@h/d"),
        ("postgresql://u@h/x?sslmode=disable", "postgresql://u@h/d?sslmode=disable"),
        ("host=h user=u", "host=h user=u dbname=d"),
    ];
    for (url, expected) in cases {
        assert_eq!(testing::with_database(url, "d"), expected);
    }
}

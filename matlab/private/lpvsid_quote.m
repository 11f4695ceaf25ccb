function q = lpvsid_quote(s)
%LPVSID_QUOTE S as one word for a POSIX shell: in single quotes, each
%   single quote written as '\''.
q = ['''' strrep(s, '''', '''\''''') ''''];
end
